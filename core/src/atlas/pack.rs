//! Packing chart boxes into the atlas: shelves filled left to right, tallest boxes first, at the
//! largest common scale (found by bisection) that fits with the gutters.

use crate::atlas::charts::cells;

/// Bisection steps on the scale: the last step changes it by 2⁻⁴⁰ of the first bound.
const STEPS: usize = 40;

/// The largest scale (texels per metre) at which boxes of `extents` (m) fit a `size`² atlas
/// with `gutter` empty cells between boxes, and the top-left cell of each box; None if even
/// one-cell boxes do not fit.
pub(crate) fn pack(
    extents: &[(f64, f64)],
    size: u32,
    gutter: u32,
) -> Option<(f64, Vec<(u32, u32)>)> {
    let mut order: Vec<usize> = (0..extents.len()).collect();
    order.sort_by(|&a, &b| extents[b].1.total_cmp(&extents[a].1));
    let area: f64 = extents.iter().map(|(w, h)| w * h).sum();
    // No box can be larger than the atlas, nor all of them together.
    let widest = extents.iter().map(|(w, h)| w.max(*h)).fold(0.0, f64::max);
    let mut hi = (f64::from(size) / area.sqrt()).min(f64::from(size) / widest) * 1.001;
    if let Some(corners) = shelves(extents, &order, hi, size, gutter) {
        return Some((hi, corners));
    }
    let mut lo = 0.0;
    let mut best = shelves(extents, &order, lo, size, gutter)?;
    for _ in 0..STEPS {
        let mid = 0.5 * (lo + hi);
        match shelves(extents, &order, mid, size, gutter) {
            Some(corners) => {
                lo = mid;
                best = corners;
            }
            None => hi = mid,
        }
    }
    Some((lo, best))
}

/// Top-left cells of the boxes at `scale` on shelves taken in `order`, if they all fit.
fn shelves(
    extents: &[(f64, f64)],
    order: &[usize],
    scale: f64,
    size: u32,
    gutter: u32,
) -> Option<Vec<(u32, u32)>> {
    let mut corners = vec![(0, 0); extents.len()];
    let (mut x, mut y, mut shelf) = (0u32, 0u32, 0u32);
    for &k in order {
        let (w, h) = cells(extents[k].0, extents[k].1, scale);
        if w > size || h > size {
            return None;
        }
        if x + w > size {
            // The first box on a shelf is its tallest.
            y += shelf + gutter;
            (x, shelf) = (0, 0);
        }
        if y + h > size {
            return None;
        }
        corners[k] = (x, y);
        shelf = shelf.max(h);
        x += w + gutter;
    }
    Some(corners)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Packed boxes stay inside the atlas with `gutter` empty cells between them, and the scale
    /// is the largest of the bisection: slightly larger does not fit.
    #[test]
    fn boxes_fit_apart_at_the_largest_scale() {
        let extents: Vec<(f64, f64)> = (0..40)
            .map(|k| (0.01 + 0.003 * (k % 7) as f64, 0.02 + 0.002 * (k % 5) as f64))
            .collect();
        let (size, gutter) = (256, 3);
        let (scale, corners) = pack(&extents, size, gutter).expect("fits");
        let boxes: Vec<_> = extents
            .iter()
            .zip(&corners)
            .map(|(&(w, h), &(x, y))| {
                let (cw, ch) = cells(w, h, scale);
                assert!(x + cw <= size && y + ch <= size);
                (x, y, x + cw, y + ch)
            })
            .collect();
        for (i, a) in boxes.iter().enumerate() {
            for b in &boxes[..i] {
                let apart = a.0 >= b.2 + gutter
                    || b.0 >= a.2 + gutter
                    || a.1 >= b.3 + gutter
                    || b.1 >= a.3 + gutter;
                assert!(apart, "{a:?} and {b:?} closer than {gutter}");
            }
        }
        let order: Vec<usize> = {
            let mut o: Vec<usize> = (0..extents.len()).collect();
            o.sort_by(|&a, &b| extents[b].1.total_cmp(&extents[a].1));
            o
        };
        assert!(shelves(&extents, &order, scale * 1.01, size, gutter).is_none());
        // Covered fraction: the boxes are a good part of the atlas.
        let used: u32 = boxes.iter().map(|b| (b.2 - b.0) * (b.3 - b.1)).sum();
        assert!(
            f64::from(used) / f64::from(size * size) > 0.5,
            "used {used}"
        );
        // Too many boxes for one cell each plus gutters.
        assert!(pack(&vec![(1.0, 1.0); 17], 8, 1).is_none());
    }
}
