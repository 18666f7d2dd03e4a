//! `Range` headers as RFC 9110 section 14.2 wants them before the file server sees one: a
//! single byte range is served (a suffix longer than the file means the whole file); an
//! unknown unit, a malformed header or several ranges are ignored, so the whole file comes
//! back with 200 rather than 416.

use axum::http::{HeaderMap, HeaderValue, header};

/// Rewrite or drop the request's `Range` for a file of `len` bytes.
pub fn normalise(headers: &mut HeaderMap, len: u64) {
    let Some(value) = headers.get(header::RANGE) else {
        return;
    };
    match value.to_str().ok().and_then(|v| single_range(v, len)) {
        Some(Some(rewritten)) => {
            if let Ok(value) = HeaderValue::from_str(&rewritten) {
                headers.insert(header::RANGE, value);
            }
        }
        Some(None) => {}
        None => {
            headers.remove(header::RANGE);
        }
    }
}

/// None: ignore the header. Some(None): pass it on as it is (a valid single range, which may
/// still be unsatisfiable: 416). Some(Some(r)): pass `r` instead.
fn single_range(value: &str, len: u64) -> Option<Option<String>> {
    let (unit, set) = value.trim().split_once('=')?;
    if !unit.trim().eq_ignore_ascii_case("bytes") || set.contains(',') {
        return None;
    }
    let (first, last) = set.trim().split_once('-')?;
    let number = |s: &str| -> Option<Option<u64>> {
        let s = s.trim();
        if s.is_empty() {
            Some(None)
        } else if s.bytes().all(|b| b.is_ascii_digit()) {
            // Too many digits for u64 is still a valid (huge) number.
            Some(Some(s.parse().unwrap_or(u64::MAX)))
        } else {
            None
        }
    };
    match (number(first)?, number(last)?) {
        (None, None) => None,
        (None, Some(0)) => None,
        // A suffix at least as long as the file selects all of it.
        (None, Some(n)) if n >= len => Some(Some(format!("bytes=0-{}", len.saturating_sub(1)))),
        (None, Some(_)) => Some(None),
        (Some(a), Some(b)) if b < a => None,
        // A last position beyond the end means the end.
        (Some(a), Some(b)) if b >= len && a < len => Some(Some(format!("bytes={a}-{}", len - 1))),
        (Some(_), _) => Some(None),
    }
}

#[cfg(test)]
mod tests {
    use super::single_range;

    #[test]
    fn ranges_follow_rfc_9110() {
        let len = 100;
        assert_eq!(single_range("bytes=8-23", len), Some(None));
        assert_eq!(single_range("bytes=8-", len), Some(None));
        assert_eq!(single_range("bytes=-10", len), Some(None));
        assert_eq!(single_range("Bytes = 8-23", len), Some(None));
        assert_eq!(
            single_range("bytes=-99999999999", len),
            Some(Some("bytes=0-99".into())),
            "a long suffix is the whole file"
        );
        assert_eq!(
            single_range("bytes=90-99999999999999999999999", len),
            Some(Some("bytes=90-99".into()))
        );
        assert_eq!(single_range("bytes=200-300", len), Some(None), "416 stays");
        for ignored in [
            "items=0-5",
            "bytes",
            "bytes=abc",
            "bytes=5-2",
            "bytes=0-1,5-6",
            "bytes=-",
            "bytes=-0",
            "garbage",
        ] {
            assert_eq!(single_range(ignored, len), None, "{ignored}");
        }
    }
}
