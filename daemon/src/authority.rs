//! Who may command the rig: a running session owns it; otherwise one client may hold a control
//! lease, which lapses unless renewed within its time to live. Commands from anyone else are
//! refused (409 `busy`); stop and the e-stop never are.

use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use lumitexel_protocol::LeaseStatus;

use crate::actor::lock;
use crate::rig::RigError;

/// Longest time to live a lease may ask for.
pub const MAX_LEASE_TTL: Duration = Duration::from_secs(600);

/// What holds the rig.
#[derive(Debug, Clone)]
enum Holder {
    Session(String),
    Lease {
        id: String,
        client: String,
        ttl: Duration,
        expires: Instant,
    },
}

/// The rig's holder, if any; shared by the rig and the `Ownership` a session keeps.
#[derive(Debug, Default)]
pub struct Authority {
    holder: Mutex<Option<Holder>>,
    leases: std::sync::atomic::AtomicU64,
}

/// A session's hold on the rig: while it lives, commands from anyone else are refused; dropped,
/// the rig is free again.
#[derive(Debug)]
pub struct Ownership {
    authority: Arc<Authority>,
}

impl Drop for Ownership {
    fn drop(&mut self) {
        let mut holder = lock(&self.authority.holder);
        if matches!(*holder, Some(Holder::Session(_))) {
            *holder = None;
        }
    }
}

/// Why a lease request was refused.
#[derive(Debug, thiserror::Error)]
pub enum LeaseError {
    #[error(transparent)]
    Held(#[from] RigError),
    #[error(
        "no lease `{id}` holds the rig (it lapsed, was released, or never was); take a new one"
    )]
    NotHeld { id: String },
    #[error("ttl_s: {ttl_s} is outside 1..={max} s")]
    Ttl { ttl_s: f64, max: u64 },
}

impl Authority {
    /// The holder now, a lapsed lease dropped first.
    fn live(&self) -> std::sync::MutexGuard<'_, Option<Holder>> {
        let mut holder = lock(&self.holder);
        if let Some(Holder::Lease { expires, id, .. }) = holder.as_ref()
            && *expires <= Instant::now()
        {
            tracing::info!(lease = %id, "control lease lapsed");
            *holder = None;
        }
        holder
    }

    /// Refused because `holder` holds the rig.
    fn held(holder: &Holder) -> RigError {
        match holder {
            Holder::Session(session) => RigError::Owned {
                session: session.clone(),
            },
            Holder::Lease {
                client, expires, ..
            } => RigError::Leased {
                client: client.clone(),
                expires_in_s: expires
                    .saturating_duration_since(Instant::now())
                    .as_secs_f64(),
            },
        }
    }

    /// Take the rig for session `session`, refused while another session or a lease holds it.
    pub fn own(self: &Arc<Self>, session: &str) -> Result<Ownership, RigError> {
        let mut holder = self.live();
        if let Some(other) = holder.as_ref() {
            return Err(Self::held(other));
        }
        *holder = Some(Holder::Session(session.to_owned()));
        Ok(Ownership {
            authority: self.clone(),
        })
    }

    /// Refuse a command unless nothing holds the rig or `lease` is the lease that does.
    pub fn check(&self, lease: Option<&str>) -> Result<(), RigError> {
        match self.live().as_ref() {
            None => Ok(()),
            Some(Holder::Lease { id, .. }) if Some(id.as_str()) == lease => Ok(()),
            Some(other) => Err(Self::held(other)),
        }
    }

    /// Give `client` a lease of `ttl`, refused while anything else holds the rig.
    pub fn lease(&self, client: &str, ttl: Duration) -> Result<LeaseStatus, LeaseError> {
        check_ttl(ttl)?;
        let mut holder = self.live();
        if let Some(other) = holder.as_ref() {
            return Err(Self::held(other).into());
        }
        let n = self
            .leases
            .fetch_add(1, std::sync::atomic::Ordering::Relaxed)
            + 1;
        // Unguessable enough to keep another client from commanding by mistake: a hash with
        // the process's random keys.
        let key =
            std::hash::BuildHasher::hash_one(&std::collections::hash_map::RandomState::new(), n);
        let id = format!("lease-{n}-{key:016x}");
        let lease = Holder::Lease {
            id,
            client: client.to_owned(),
            ttl,
            expires: Instant::now() + ttl,
        };
        *holder = Some(lease);
        tracing::info!(client, ttl_s = ttl.as_secs_f64(), "control lease taken");
        Ok(status(holder.as_ref()).expect("just taken"))
    }

    /// Renew lease `id` for `ttl` more (its own when `None`).
    pub fn renew(&self, id: &str, ttl: Option<Duration>) -> Result<LeaseStatus, LeaseError> {
        if let Some(ttl) = ttl {
            check_ttl(ttl)?;
        }
        let mut holder = self.live();
        match holder.as_mut() {
            Some(Holder::Lease {
                id: held,
                ttl: kept,
                expires,
                ..
            }) if held == id => {
                *kept = ttl.unwrap_or(*kept);
                *expires = Instant::now() + *kept;
            }
            _ => return Err(LeaseError::NotHeld { id: id.to_owned() }),
        }
        Ok(status(holder.as_ref()).expect("just renewed"))
    }

    /// Give lease `id` up.
    pub fn release(&self, id: &str) -> Result<(), LeaseError> {
        let mut holder = self.live();
        match holder.as_ref() {
            Some(Holder::Lease { id: held, .. }) if held == id => {
                *holder = None;
                Ok(())
            }
            _ => Err(LeaseError::NotHeld { id: id.to_owned() }),
        }
    }

    /// The lease holding the rig, if one does.
    pub fn current(&self) -> Option<LeaseStatus> {
        status(self.live().as_ref())
    }
}

fn check_ttl(ttl: Duration) -> Result<(), LeaseError> {
    if ttl < Duration::from_secs(1) || ttl > MAX_LEASE_TTL {
        return Err(LeaseError::Ttl {
            ttl_s: ttl.as_secs_f64(),
            max: MAX_LEASE_TTL.as_secs(),
        });
    }
    Ok(())
}

fn status(holder: Option<&Holder>) -> Option<LeaseStatus> {
    match holder? {
        Holder::Lease {
            id,
            client,
            ttl,
            expires,
        } => Some(LeaseStatus {
            id: id.clone(),
            client: client.clone(),
            ttl_s: ttl.as_secs_f64(),
            expires_in_s: expires
                .saturating_duration_since(Instant::now())
                .as_secs_f64(),
        }),
        Holder::Session(_) => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_lease_admits_its_holder_refuses_others_and_lapses_unless_renewed() {
        let authority = Arc::new(Authority::default());
        let lease = authority.lease("bench", Duration::from_secs(1)).unwrap();
        assert!(authority.check(Some(&lease.id)).is_ok());
        let refused = authority.check(None).unwrap_err();
        assert!(refused.to_string().contains("`bench`"), "{refused}");
        assert!(authority.check(Some("lease-0-forged")).is_err());
        assert!(
            authority.own("session-1").is_err(),
            "no session under a lease"
        );
        assert!(matches!(
            authority.lease("other", Duration::from_secs(5)),
            Err(LeaseError::Held(RigError::Leased { .. }))
        ));
        std::thread::sleep(Duration::from_millis(600));
        authority.renew(&lease.id, None).unwrap();
        std::thread::sleep(Duration::from_millis(600));
        assert!(authority.check(Some(&lease.id)).is_ok(), "renewed in time");
        std::thread::sleep(Duration::from_millis(1100));
        assert!(authority.check(None).is_ok(), "lapsed");
        assert!(matches!(
            authority.renew(&lease.id, None),
            Err(LeaseError::NotHeld { .. })
        ));
        assert!(authority.current().is_none());
    }

    #[test]
    fn a_session_owns_until_dropped_and_leases_are_bounded() {
        let authority = Arc::new(Authority::default());
        let owned = authority.own("s").unwrap();
        assert!(matches!(authority.check(None), Err(RigError::Owned { .. })));
        assert!(authority.lease("c", Duration::from_secs(5)).is_err());
        drop(owned);
        assert!(authority.check(None).is_ok());
        assert!(matches!(
            authority.lease("c", Duration::from_secs(3600)),
            Err(LeaseError::Ttl { .. })
        ));
        let lease = authority.lease("c", Duration::from_secs(5)).unwrap();
        authority.release(&lease.id).unwrap();
        assert!(authority.check(None).is_ok());
    }
}
