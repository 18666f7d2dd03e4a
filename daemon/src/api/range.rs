//! `Range` headers as RFC 9110 section 14.2 wants them before the file server sees one: a
//! single byte range (the unit in any case, spaces allowed, leading zeros) is passed on in the
//! one spelling the file server reads (a suffix longer than the file means all of it); an
//! unknown unit, a malformed header or several ranges are ignored, so the whole file comes
//! back with 200 rather than 416.

use axum::http::{HeaderMap, HeaderValue, header};

/// Rewrite or drop the request's `Range` for a file of `len` bytes.
pub fn normalise(headers: &mut HeaderMap, len: u64) {
    let Some(value) = headers.get(header::RANGE) else {
        return;
    };
    let canonical = value
        .to_str()
        .ok()
        .and_then(|v| single_range(v, len))
        .and_then(|r| HeaderValue::from_str(&r).ok());
    match canonical {
        Some(value) => {
            headers.insert(header::RANGE, value);
        }
        None => {
            headers.remove(header::RANGE);
        }
    }
}

/// The range as `bytes=a-b` (a start at or past the end stays, for a 416), or None to ignore
/// the header.
fn single_range(value: &str, len: u64) -> Option<String> {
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
    let end = len.saturating_sub(1);
    match (number(first)?, number(last)?) {
        (None, None) | (None, Some(0)) => None,
        // A suffix at least as long as the file selects all of it.
        (None, Some(n)) => Some(format!("bytes={}-{end}", len.saturating_sub(n))),
        (Some(a), Some(b)) if b < a => None,
        // A start past the end is unsatisfiable; the file server answers 416.
        (Some(a), _) if a >= len => Some(format!("bytes={a}-")),
        (Some(a), None) => Some(format!("bytes={a}-{end}")),
        (Some(a), Some(b)) => Some(format!("bytes={a}-{}", b.min(end))),
    }
}

#[cfg(test)]
mod tests {
    use super::single_range;

    #[test]
    fn ranges_follow_rfc_9110() {
        let len = 100;
        let same = |v: &str| single_range(v, len);
        assert_eq!(same("bytes=8-23").as_deref(), Some("bytes=8-23"));
        assert_eq!(same("bytes=8-").as_deref(), Some("bytes=8-99"));
        assert_eq!(same("bytes=-10").as_deref(), Some("bytes=90-99"));
        assert_eq!(same("Bytes = 08-23").as_deref(), Some("bytes=8-23"));
        assert_eq!(
            same("bytes=-99999999999").as_deref(),
            Some("bytes=0-99"),
            "a long suffix is the whole file"
        );
        assert_eq!(
            same("bytes=90-99999999999999999999999").as_deref(),
            Some("bytes=90-99")
        );
        assert_eq!(
            same("bytes=200-300").as_deref(),
            Some("bytes=200-"),
            "416 stays"
        );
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
            assert_eq!(same(ignored), None, "{ignored}");
        }
    }
}
