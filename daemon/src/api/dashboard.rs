//! `GET /`: a small dashboard page: open operator prompts with their answers, the devices,
//! captures and the live event stream.

use axum::response::Html;

const PAGE: &str = include_str!("dashboard.html");

/// The page; it reads `?token=` from its own address and passes it on to the API.
pub async fn page() -> Html<&'static str> {
    Html(PAGE)
}
