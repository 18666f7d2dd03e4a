//! The G-code subset the GRBL emulator executes, parsed into one block per line; refusals
//! carry GRBL 1.1's `error:N` code.

/// G0 (rapid) or G1 (feed).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Motion {
    Rapid,
    Feed,
}

/// G92 (set the offset so the current position reads as the words) or G92.1 (clear it).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Offset {
    Set,
    Clear,
}

/// The words of one line.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Block {
    pub motion: Option<Motion>,
    /// G90 (true) or G91 (false).
    pub absolute: Option<bool>,
    /// G20 (true) or G21 (false).
    pub inches: Option<bool>,
    pub offset: Option<Offset>,
    /// G53: this block's target is in machine coordinates.
    pub machine_coordinates: bool,
    pub feed: Option<f64>,
    pub axes: [Option<f64>; 4],
}

impl Block {
    pub fn has_axis_words(&self) -> bool {
        self.axes.iter().any(Option::is_some)
    }
}

/// Modal groups a block may name once each.
#[derive(Default)]
struct Groups {
    motion: bool,
    distance: bool,
    units: bool,
    feed_mode: bool,
    plane: bool,
    non_modal: bool,
}

fn once(seen: &mut bool) -> Result<(), u8> {
    if std::mem::replace(seen, true) {
        Err(21)
    } else {
        Ok(())
    }
}

fn set_word(slot: &mut Option<f64>, value: f64) -> Result<(), u8> {
    if slot.replace(value).is_some() {
        Err(25)
    } else {
        Ok(())
    }
}

/// Parse one G-code line (comments and spaces allowed).
pub fn parse(line: &str) -> Result<Block, u8> {
    let mut text = String::new();
    let mut in_comment = false;
    for c in line.chars() {
        match c {
            '(' => in_comment = true,
            ')' => in_comment = false,
            ';' if !in_comment => break,
            c if !in_comment && !c.is_whitespace() => text.push(c.to_ascii_uppercase()),
            _ => {}
        }
    }
    let mut block = Block::default();
    let mut groups = Groups::default();
    let (mut line_number, mut spindle, mut tool) = (None, None, None);
    let mut chars = text.chars().peekable();
    while let Some(letter) = chars.next() {
        if !letter.is_ascii_alphabetic() {
            return Err(1);
        }
        let mut number = String::new();
        while let Some(&c) = chars.peek() {
            if c.is_ascii_digit() || matches!(c, '.' | '-' | '+') {
                number.push(c);
                chars.next();
            } else {
                break;
            }
        }
        let value: f64 = number.parse().map_err(|_| 2)?;
        match letter {
            'G' => match (value * 10.0).round() as i64 {
                0 | 10 => {
                    once(&mut groups.motion)?;
                    block.motion = Some(if value < 0.5 {
                        Motion::Rapid
                    } else {
                        Motion::Feed
                    });
                }
                900 | 910 => {
                    once(&mut groups.distance)?;
                    block.absolute = Some(value < 90.5);
                }
                200 | 210 => {
                    once(&mut groups.units)?;
                    block.inches = Some(value < 20.5);
                }
                940 => once(&mut groups.feed_mode)?,
                170 | 180 | 190 => once(&mut groups.plane)?,
                540 => {}
                530 => {
                    once(&mut groups.non_modal)?;
                    block.machine_coordinates = true;
                }
                920 | 921 => {
                    once(&mut groups.non_modal)?;
                    block.offset = Some(if value < 92.05 {
                        Offset::Set
                    } else {
                        Offset::Clear
                    });
                }
                _ => return Err(20),
            },
            'M' => match value as i64 {
                0 | 1 | 2 | 5 | 9 | 30 => {}
                _ => return Err(20),
            },
            'N' => {
                if value < 0.0 || value.fract() != 0.0 || value > 9_999_999.0 {
                    return Err(27);
                }
                set_word(&mut line_number, value)?;
            }
            'F' => {
                if value < 0.0 {
                    return Err(4);
                }
                set_word(&mut block.feed, value)?;
            }
            'S' => set_word(&mut spindle, value)?,
            'T' => set_word(&mut tool, value)?,
            'X' | 'Y' | 'Z' | 'A' => {
                let i = "XYZA".find(letter).unwrap_or(0);
                set_word(&mut block.axes[i], value)?;
            }
            _ => return Err(20),
        }
    }
    if block.offset == Some(Offset::Set) {
        if block.motion.is_some() {
            return Err(24);
        }
        if !block.has_axis_words() {
            return Err(26);
        }
    }
    Ok(block)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_moves_and_modes() {
        let b = parse("G21 G90 G94 G1 X12.5 a-3 F600 (comment) ; tail").unwrap();
        assert_eq!(b.motion, Some(Motion::Feed));
        assert_eq!(
            (b.absolute, b.inches, b.feed),
            (Some(true), Some(false), Some(600.0))
        );
        assert_eq!(b.axes, [Some(12.5), None, None, Some(-3.0)]);
        assert_eq!(parse("G92 X0").unwrap().offset, Some(Offset::Set));
    }

    #[test]
    fn refusals_carry_grbl_codes() {
        for (line, code) in [
            ("1G1", 1),
            ("G1 X1..2", 2),
            ("G1 F-5", 4),
            ("G2 X1", 20),
            ("B3", 20),
            ("G0 G1 X1", 21),
            ("G90 G91", 21),
            ("G1 X1 X2", 25),
            ("G92 G1 X1", 24),
            ("G92", 26),
            ("N-1 G1 X1", 27),
        ] {
            assert_eq!(parse(line), Err(code), "{line}");
        }
    }
}
