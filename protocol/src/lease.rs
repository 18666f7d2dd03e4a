//! Control leases: one client at a time may command the rig outside a session, for as long as
//! it renews its lease; its commands carry the lease id in the `x-lumitexel-lease` header.

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

/// Header a leaseholder's commands carry its lease id in.
pub const LEASE_HEADER: &str = "x-lumitexel-lease";

/// Body of `POST /api/v1/lease` (take) and `POST /api/v1/lease/{id}` (renew).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(default, deny_unknown_fields)]
pub struct LeaseRequest {
    /// Who holds it, for people reading a refusal (`"bench laptop"`).
    pub client: Option<String>,
    /// Time to live, seconds (1..=600; default 30): the lease lapses unless renewed within it.
    pub ttl_s: Option<f64>,
}

/// The lease that holds the rig.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct LeaseStatus {
    /// Send it in the `x-lumitexel-lease` header of every command.
    pub id: String,
    pub client: String,
    /// Time to live, seconds.
    pub ttl_s: f64,
    /// Seconds until it lapses unless renewed.
    pub expires_in_s: f64,
}
