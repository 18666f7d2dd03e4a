//! The Enttec DMX USB Pro message format, pure: `0x7E, label, length LSB, length MSB, payload,
//! 0xE7`. Label 6 sends a DMX universe (start code 0 and 24–512 channels); label 3 asks for the
//! widget's parameters (firmware version, break and mark-after-break times, refresh rate).

/// First byte of every message.
pub const START: u8 = 0x7E;
/// Last byte of every message.
pub const END: u8 = 0xE7;
/// Get widget parameters (request and reply).
pub const LABEL_GET_PARAMETERS: u8 = 3;
/// Output only: send a DMX packet.
pub const LABEL_SEND_DMX: u8 = 6;
/// Fewest channels a DMX packet may carry.
pub const MIN_CHANNELS: usize = 24;
/// Most channels in a universe.
pub const MAX_CHANNELS: usize = 512;
/// Longest payload of any message this driver sends or reads.
const MAX_PAYLOAD: usize = MAX_CHANNELS + 1;

/// One message to the widget.
pub fn message(label: u8, payload: &[u8]) -> Vec<u8> {
    let [lsb, msb] = (payload.len() as u16).to_le_bytes();
    let mut out = Vec::with_capacity(payload.len() + 5);
    out.extend_from_slice(&[START, label, lsb, msb]);
    out.extend_from_slice(payload);
    out.push(END);
    out
}

/// A DMX packet with `levels` (24–512 channels, channel 1 first) behind start code 0.
pub fn dmx_packet(levels: &[u8]) -> Vec<u8> {
    debug_assert!((MIN_CHANNELS..=MAX_CHANNELS).contains(&levels.len()));
    let mut payload = Vec::with_capacity(levels.len() + 1);
    payload.push(0x00);
    payload.extend_from_slice(levels);
    message(LABEL_SEND_DMX, &payload)
}

/// The parameters request (no user configuration bytes wanted).
pub fn parameters_request() -> Vec<u8> {
    message(LABEL_GET_PARAMETERS, &[0, 0])
}

/// The widget's answer to the parameters request.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Parameters {
    /// Firmware version, major in the high byte.
    pub firmware: u16,
    /// Break time, 10.67 µs units.
    pub break_time: u8,
    /// Mark-after-break time, 10.67 µs units.
    pub mab_time: u8,
    /// Output rate, packets per second (0 = as fast as possible).
    pub refresh_rate: u8,
}

/// A message read back from the widget.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Message {
    pub label: u8,
    pub payload: Vec<u8>,
}

/// The first whole message in `buf` and the bytes it used (garbage before it included);
/// `None` while it is incomplete.
pub fn next_message(buf: &[u8]) -> Option<(Message, usize)> {
    let start = buf.iter().position(|&b| b == START)?;
    let header = buf.get(start..start + 4)?;
    let length = usize::from(u16::from_le_bytes([header[2], header[3]]));
    let end = start + 4 + length;
    if length > MAX_PAYLOAD || *buf.get(end)? != END {
        // Not a message after all: resynchronise on the next start byte.
        let (message, used) = next_message(&buf[start + 1..])?;
        return Some((message, start + 1 + used));
    }
    let message = Message {
        label: header[1],
        payload: buf[start + 4..end].to_vec(),
    };
    Some((message, end + 1))
}

impl Parameters {
    /// Read a label 3 reply payload.
    pub fn parse(payload: &[u8]) -> Option<Self> {
        match payload {
            [lo, hi, break_time, mab_time, refresh_rate, ..] => Some(Self {
                firmware: u16::from_le_bytes([*lo, *hi]),
                break_time: *break_time,
                mab_time: *mab_time,
                refresh_rate: *refresh_rate,
            }),
            _ => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn packets_carry_the_start_code_and_length() {
        let mut levels = vec![0u8; 300];
        levels[0] = 7;
        let packet = dmx_packet(&levels);
        assert_eq!(&packet[..6], &[0x7E, 6, 0x2D, 0x01, 0x00, 7]);
        assert_eq!((packet.len(), packet[packet.len() - 1]), (306, 0xE7));
        assert_eq!(parameters_request(), vec![0x7E, 3, 2, 0, 0, 0, 0xE7]);
    }

    #[test]
    fn messages_are_found_after_garbage_and_incomplete_ones_wait() {
        let reply = message(3, &[0x44, 0x01, 9, 1, 40]);
        let mut stream = vec![0x00, 0x7E, 0x11];
        stream.extend_from_slice(&reply);
        let (m, used) = next_message(&stream).unwrap();
        assert_eq!((m.label, used), (3, stream.len()));
        let p = Parameters::parse(&m.payload).unwrap();
        assert_eq!((p.firmware, p.refresh_rate), (0x0144, 40));
        assert_eq!(next_message(&reply[..reply.len() - 1]), None);
    }
}
