//! The wire protocol between the host and the ground station (see `PROTOCOL.md`).
//!
//! A frame is `COBS(payload ‖ CRC-16) ‖ 0x00`: COBS removes every zero byte from the
//! encoded data, so a zero ends each frame and a receiver re-synchronises after any noise
//! at the next zero. The CRC is CRC-16/CCITT-FALSE over the payload, little endian. The
//! payload starts with the protocol version, the message type and a sequence number.
//! Nothing here panics on any byte sequence: every malformed input is a [`FrameError`].

use crc::{Crc, CRC_16_IBM_3740};

pub mod device;

/// The protocol version this crate speaks.
pub const VERSION: u8 = 1;

/// The longest encoded frame, zero included; longer runs of bytes are noise.
pub const MAX_FRAME: usize = 64;

const CRC16: Crc<u16> = Crc::<u16>::new(&CRC_16_IBM_3740);

/// Message type bytes.
mod kind {
    pub const COMMAND: u8 = 1;
    pub const STATE: u8 = 2;
    pub const HELLO: u8 = 3;
    pub const HELLO_ACK: u8 = 4;
}

/// Host to device: the steering command.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Command {
    /// Sequence number; the device applies only commands newer than the last applied.
    pub seq: u32,
    /// Steering input, -1 ..= 1 (the device clamps and rate-limits it).
    pub u: f32,
    /// Arm the motor; a disarmed device holds neutral.
    pub arm: bool,
    /// The host's clock \[µs\].
    pub host_time_us: u64,
}

/// Status bits of a [`State`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub struct Status {
    /// The motor is armed.
    pub armed: bool,
    /// The watchdog fired: neutral steering, latched until a fresh armed command.
    pub failsafe: bool,
    /// An encoder reports a fault; its angle is not to be trusted.
    pub encoder_fault: bool,
}

impl Status {
    fn to_byte(self) -> u8 {
        u8::from(self.armed) | u8::from(self.failsafe) << 1 | u8::from(self.encoder_fault) << 2
    }
    fn from_byte(b: u8) -> Result<Self, FrameError> {
        if b & !0b111 != 0 {
            return Err(FrameError::Field("status has unknown bits"));
        }
        Ok(Status {
            armed: b & 1 != 0,
            failsafe: b & 2 != 0,
            encoder_fault: b & 4 != 0,
        })
    }
}

/// Device to host, free-running at 100-200 Hz: what the ground station measures.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct State {
    /// The device's sequence number.
    pub seq: u32,
    /// The sequence number of the last command applied.
    pub command_seq: u32,
    /// Raw angle of the front line's first encoder (θ before calibration) \[rad\].
    pub angle_1: f32,
    /// Raw angle of the second encoder (φ before calibration) \[rad\].
    pub angle_2: f32,
    /// Steering motor position (difference of the steering lines) [-1 ..= 1].
    pub motor_position: f32,
    /// The `u` the device applied after clamping and rate limiting.
    pub u_applied: f32,
    /// Status bits.
    pub status: Status,
    /// Frames the device received that failed to decode.
    pub bad_frames: u32,
    /// The device's clock \[µs\].
    pub device_time_us: u64,
}

/// Every message of the protocol.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Message {
    /// Host to device.
    Command(Command),
    /// Device to host.
    State(State),
    /// Host to device at connection: the host's protocol version is in the header.
    Hello {
        /// Sequence number.
        seq: u32,
    },
    /// Device to host, answering [`Message::Hello`]: the device's version is in the header.
    HelloAck {
        /// The Hello's sequence number.
        seq: u32,
        /// A device identifier.
        device_id: u32,
    },
}

/// Why bytes are not a valid frame.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum FrameError {
    /// The frame is longer than [`MAX_FRAME`].
    #[error("frame longer than {MAX_FRAME} bytes")]
    TooLong,
    /// COBS decoding failed.
    #[error("not a COBS frame")]
    Cobs,
    /// Fewer bytes than a header and a CRC.
    #[error("frame of {0} bytes is too short")]
    TooShort(usize),
    /// The CRC does not match.
    #[error("CRC mismatch")]
    Crc,
    /// The peer speaks another protocol version.
    #[error("protocol version {0}, this host speaks {VERSION}")]
    Version(u8),
    /// Unknown message type.
    #[error("unknown message type {0}")]
    Kind(u8),
    /// The payload has the wrong length for its type.
    #[error("message type {kind} with {len} payload bytes")]
    Length {
        /// The type.
        kind: u8,
        /// The bytes after the header.
        len: usize,
    },
    /// A field holds an impossible value.
    #[error("bad field: {0}")]
    Field(&'static str),
}

/// The bytes of a message's payload (header included).
fn payload(message: &Message) -> Vec<u8> {
    let mut p = vec![VERSION];
    match message {
        Message::Command(c) => {
            p.push(kind::COMMAND);
            p.extend_from_slice(&c.seq.to_le_bytes());
            p.extend_from_slice(&c.u.to_le_bytes());
            p.push(u8::from(c.arm));
            p.extend_from_slice(&c.host_time_us.to_le_bytes());
        }
        Message::State(s) => {
            p.push(kind::STATE);
            p.extend_from_slice(&s.seq.to_le_bytes());
            p.extend_from_slice(&s.command_seq.to_le_bytes());
            for x in [s.angle_1, s.angle_2, s.motor_position, s.u_applied] {
                p.extend_from_slice(&x.to_le_bytes());
            }
            p.push(s.status.to_byte());
            p.extend_from_slice(&s.bad_frames.to_le_bytes());
            p.extend_from_slice(&s.device_time_us.to_le_bytes());
        }
        Message::Hello { seq } => {
            p.push(kind::HELLO);
            p.extend_from_slice(&seq.to_le_bytes());
        }
        Message::HelloAck { seq, device_id } => {
            p.push(kind::HELLO_ACK);
            p.extend_from_slice(&seq.to_le_bytes());
            p.extend_from_slice(&device_id.to_le_bytes());
        }
    }
    p
}

/// `seq` is newer than `last` in serial-number arithmetic (RFC 1982 for 32 bits): the
/// counters may wrap.
pub fn seq_is_newer(seq: u32, last: u32) -> bool {
    (seq.wrapping_sub(last) as i32) > 0
}

impl State {
    /// Why the state cannot be a real device's, if it cannot: `motor_position` and
    /// `u_applied` are normalised steering in [-1, 1] (to f32 rounding).
    pub fn implausible(&self) -> Option<&'static str> {
        let steering = |x: f32| (-1.0001..=1.0001).contains(&x);
        if !steering(self.motor_position) {
            Some("a motor position outside [-1, 1]")
        } else if !steering(self.u_applied) {
            Some("an applied steering outside [-1, 1]")
        } else {
            None
        }
    }
}

/// The complete frame of a message, terminating zero included.
pub fn encode(message: &Message) -> Vec<u8> {
    encode_with_version(message, VERSION)
}

/// The frame of `message` as a peer of protocol `version` would send it: the version
/// byte replaced, the CRC computed over the result. A host receiving it from a device
/// of another version gets [`FrameError::Version`] (the simulator's version fault).
pub fn encode_with_version(message: &Message, version: u8) -> Vec<u8> {
    let mut data = payload(message);
    data[0] = version;
    let crc = CRC16.checksum(&data);
    data.extend_from_slice(&crc.to_le_bytes());
    frame(&data)
}

/// The frame of `message` with one bit flipped in its payload ‖ CRC before COBS
/// encoding, as a line error would leave it: still a well-formed COBS frame, so the
/// receiver's CRC check is what fails (CRC-16 catches every single-bit error). Bit
/// `bit % 8` of byte `index % len` is flipped; for the simulator's corruption fault.
pub fn encode_corrupted(message: &Message, index: usize, bit: u32) -> Vec<u8> {
    let mut data = payload(message);
    let crc = CRC16.checksum(&data);
    data.extend_from_slice(&crc.to_le_bytes());
    let i = index % data.len();
    data[i] ^= 1 << (bit % 8);
    frame(&data)
}

/// COBS-encodes payload ‖ CRC and appends the terminating zero.
fn frame(data: &[u8]) -> Vec<u8> {
    let mut frame = cobs::encode_vec(data);
    frame.push(0);
    frame
}

/// Reads little-endian fields off a byte slice.
struct Fields<'a>(&'a [u8]);

impl Fields<'_> {
    fn take<const N: usize>(&mut self) -> [u8; N] {
        let mut out = [0u8; N];
        out.copy_from_slice(&self.0[..N]);
        self.0 = &self.0[N..];
        out
    }
    fn u32(&mut self) -> u32 {
        u32::from_le_bytes(self.take())
    }
    fn u64(&mut self) -> u64 {
        u64::from_le_bytes(self.take())
    }
    fn f32(&mut self) -> Result<f32, FrameError> {
        let x = f32::from_le_bytes(self.take());
        if x.is_finite() {
            Ok(x)
        } else {
            Err(FrameError::Field("a number is not finite"))
        }
    }
}

/// Decodes one frame's bytes (without the terminating zero).
pub fn decode(frame: &[u8]) -> Result<Message, FrameError> {
    if frame.len() >= MAX_FRAME {
        return Err(FrameError::TooLong);
    }
    let data = cobs::decode_vec(frame).map_err(|_| FrameError::Cobs)?;
    if data.len() < 2 + 4 + 2 {
        return Err(FrameError::TooShort(data.len()));
    }
    let (body, crc) = data.split_at(data.len() - 2);
    if CRC16.checksum(body) != u16::from_le_bytes([crc[0], crc[1]]) {
        return Err(FrameError::Crc);
    }
    if body[0] != VERSION {
        return Err(FrameError::Version(body[0]));
    }
    let (kind, rest) = (body[1], &body[2..]);
    let expected = match kind {
        kind::COMMAND => 4 + 4 + 1 + 8,
        kind::STATE => 4 + 4 + 4 * 4 + 1 + 4 + 8,
        kind::HELLO => 4,
        kind::HELLO_ACK => 8,
        other => return Err(FrameError::Kind(other)),
    };
    if rest.len() != expected {
        return Err(FrameError::Length {
            kind,
            len: rest.len(),
        });
    }
    let mut f = Fields(rest);
    Ok(match kind {
        kind::COMMAND => {
            let seq = f.u32();
            let u = f.f32()?;
            let arm = match f.take::<1>()[0] {
                0 => false,
                1 => true,
                _ => return Err(FrameError::Field("arm is neither 0 nor 1")),
            };
            Message::Command(Command {
                seq,
                u,
                arm,
                host_time_us: f.u64(),
            })
        }
        kind::STATE => Message::State(State {
            seq: f.u32(),
            command_seq: f.u32(),
            angle_1: f.f32()?,
            angle_2: f.f32()?,
            motor_position: f.f32()?,
            u_applied: f.f32()?,
            status: Status::from_byte(f.take::<1>()[0])?,
            bad_frames: f.u32(),
            device_time_us: f.u64(),
        }),
        kind::HELLO => Message::Hello { seq: f.u32() },
        _ => Message::HelloAck {
            seq: f.u32(),
            device_id: f.u32(),
        },
    })
}

/// Splits a byte stream into frames at the zeros and decodes them; keeps a partial frame
/// for the next bytes. Over-long runs without a zero are dropped as noise.
#[derive(Clone, Debug, Default)]
pub struct FrameReader {
    buffer: Vec<u8>,
    overflowed: bool,
}

impl FrameReader {
    /// A reader with nothing buffered.
    pub fn new() -> Self {
        Self::default()
    }

    /// Feeds bytes; returns every frame they complete, decoded or with its error.
    pub fn push(&mut self, bytes: &[u8]) -> Vec<Result<Message, FrameError>> {
        let mut out = Vec::new();
        for &b in bytes {
            if b == 0 {
                if self.overflowed {
                    out.push(Err(FrameError::TooLong));
                } else if !self.buffer.is_empty() {
                    out.push(decode(&self.buffer));
                }
                self.buffer.clear();
                self.overflowed = false;
            } else if self.buffer.len() < MAX_FRAME {
                self.buffer.push(b);
            } else {
                self.overflowed = true;
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn the_crc_is_crc16_ccitt_false() {
        // The catalogue's check value of CRC-16/CCITT-FALSE (IBM-3740) for "123456789".
        assert_eq!(CRC16.checksum(b"123456789"), 0x29b1);
    }

    fn state() -> State {
        State {
            seq: 7,
            command_seq: 5,
            angle_1: 0.5,
            angle_2: -0.25,
            motor_position: 0.1,
            u_applied: 0.1,
            status: Status {
                armed: true,
                failsafe: false,
                encoder_fault: true,
            },
            bad_frames: 3,
            device_time_us: 123_456_789,
        }
    }

    #[test]
    fn frames_end_with_their_only_zero() {
        let frame = encode(&Message::State(state()));
        assert_eq!(frame.last(), Some(&0));
        assert!(!frame[..frame.len() - 1].contains(&0));
        assert!(frame.len() < MAX_FRAME);
    }

    #[test]
    fn a_flipped_bit_or_another_version_is_an_error() {
        let mut frame = encode(&Message::Hello { seq: 1 });
        let n = frame.len() - 1;
        assert_eq!(decode(&frame[..n]), Ok(Message::Hello { seq: 1 }));
        frame[2] ^= 0x04;
        assert!(decode(&frame[..n]).is_err());
        let mut data = vec![2, kind::HELLO, 1, 0, 0, 0];
        let crc = CRC16.checksum(&data);
        data.extend_from_slice(&crc.to_le_bytes());
        assert_eq!(
            decode(&cobs::encode_vec(&data)),
            Err(FrameError::Version(2))
        );
    }

    #[test]
    fn frames_of_another_version_or_with_a_flipped_bit_are_refused_for_that_reason() {
        let ack = Message::HelloAck {
            seq: 3,
            device_id: 9,
        };
        let frame = encode_with_version(&ack, 2);
        let n = frame.len() - 1;
        assert_eq!(decode(&frame[..n]), Err(FrameError::Version(2)));
        assert_eq!(encode_with_version(&ack, VERSION), encode(&ack));
        let state = Message::State(state());
        let payload_and_crc = 2 + 37 + 2;
        for index in 0..payload_and_crc {
            for bit in 0..8 {
                let frame = encode_corrupted(&state, index, bit);
                assert_eq!(frame.iter().filter(|&&b| b == 0).count(), 1);
                let n = frame.len() - 1;
                assert_eq!(decode(&frame[..n]), Err(FrameError::Crc), "{index} {bit}");
            }
        }
    }

    #[test]
    fn the_reader_resynchronises_after_noise() {
        // Noise without a zero spoils the frame it runs into; the next zero resynchronises.
        let mut reader = FrameReader::new();
        let mut bytes = vec![0x13, 0x37, 0xff];
        bytes.extend(encode(&Message::State(state())));
        bytes.extend(std::iter::repeat_n(0x55, 200));
        bytes.push(0);
        bytes.extend(encode(&Message::Hello { seq: 9 }));
        bytes.extend(encode(&Message::State(state())));
        let frames = reader.push(&bytes);
        assert_eq!(frames.len(), 4, "{frames:?}");
        assert!(frames[0].is_err(), "noise and frame run together");
        assert_eq!(frames[1], Err(FrameError::TooLong));
        assert_eq!(frames[2], Ok(Message::Hello { seq: 9 }));
        assert_eq!(frames[3], Ok(Message::State(state())));
        // A frame split across reads is kept whole.
        let frame = encode(&Message::Hello { seq: 4 });
        assert!(reader.push(&frame[..3]).is_empty());
        assert_eq!(
            reader.push(&frame[3..]),
            vec![Ok(Message::Hello { seq: 4 })]
        );
    }

    #[test]
    fn seeded_random_and_mutated_bytes_never_panic() {
        let mut seed = 0x9e37_79b9_7f4a_7c15u64;
        let mut next = || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            seed
        };
        let valid = encode(&Message::State(state()));
        let mut reader = FrameReader::new();
        let mut decoded = 0;
        for _ in 0..20_000 {
            let mut bytes: Vec<u8> = if next() % 2 == 0 {
                (0..next() % 80).map(|_| next() as u8).collect()
            } else {
                let mut m = valid.clone();
                for _ in 0..1 + next() % 3 {
                    let i = (next() as usize) % m.len();
                    m[i] ^= 1 << (next() % 8);
                }
                m
            };
            bytes.push(0);
            decoded += reader.push(&bytes).iter().filter(|r| r.is_ok()).count();
            let _ = decode(&bytes);
        }
        // A mutated frame passes the CRC about once in 65536 tries.
        assert!(decoded < 20, "{decoded} random frames decoded");
    }

    proptest! {
        #[test]
        fn every_message_round_trips(seq in any::<u32>(), command_seq in any::<u32>(), a in -10.0f32..10.0, b in -10.0f32..10.0,
                                     m in -1.0f32..1.0, u in -1.0f32..1.0, bits in 0u8..8, bad in any::<u32>(), time in any::<u64>(), arm in any::<bool>()) {
            let messages = [
                Message::Command(Command { seq, u, arm, host_time_us: time }),
                Message::State(State { seq, command_seq, angle_1: a, angle_2: b, motor_position: m, u_applied: u,
                    status: Status::from_byte(bits).unwrap(), bad_frames: bad, device_time_us: time }),
                Message::Hello { seq },
                Message::HelloAck { seq, device_id: bad },
            ];
            for message in messages {
                let frame = encode(&message);
                prop_assert_eq!(decode(&frame[..frame.len() - 1]), Ok(message));
                let mut reader = FrameReader::new();
                prop_assert_eq!(reader.push(&frame), vec![Ok(message)]);
            }
        }
    }
}
