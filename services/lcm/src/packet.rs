//! LCM UDP packet formats (LC02 short messages and LC03 fragments) and fragment reassembly.
//!
//! ```text
//! LC02: magic u32 = 0x4c433032 | seqno u32 | channel bytes, NUL | payload
//! LC03: magic u32 = 0x4c433033 | seqno u32 | msg_size u32 | fragment_offset u32
//!       | fragment_no u16 | fragments_in_msg u16 | (fragment 0 only: channel, NUL) | data
//! ```
//! All integers big-endian. A message whose channel + NUL + payload exceeds
//! [`SHORT_MESSAGE_MAX_SIZE`] is sent as fragments of at most [`FRAGMENT_MAX_PAYLOAD`] bytes of
//! (channel + NUL +) data each; `fragment_offset` counts payload bytes only.

use std::collections::HashMap;
use std::net::SocketAddr;

pub const MAGIC_SHORT: u32 = 0x4c43_3032;
pub const MAGIC_LONG: u32 = 0x4c43_3033;
/// Largest channel + NUL + payload sent as one LC02 datagram (liblcm's value).
pub const SHORT_MESSAGE_MAX_SIZE: usize = 65499;
/// Largest (channel + NUL +) data carried by one LC03 fragment (liblcm's value).
pub const FRAGMENT_MAX_PAYLOAD: usize = 65487;
/// LCM channel names are at most 63 bytes.
pub const MAX_CHANNEL_LEN: usize = 63;
const SHORT_HEADER: usize = 8;
const LONG_HEADER: usize = 20;

/// Why a datagram was dropped. Every reason is counted separately.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Reject {
    /// Shorter than its header.
    Truncated,
    /// Neither LC02 nor LC03.
    BadMagic,
    /// No NUL within the packet / fragment.
    UnterminatedChannel,
    /// Channel name over 63 bytes.
    ChannelTooLong,
    /// Channel name not valid UTF-8.
    ChannelNotUtf8,
    /// Declared message size over the receiver's limit.
    MessageTooLarge,
    /// Fragment number, count, offset or size inconsistent with the message.
    BadFragment,
    /// A fragment disagreed with earlier fragments of the same message.
    InconsistentFragment,
    /// An incomplete message was evicted to bound memory.
    Evicted,
}

impl Reject {
    pub const ALL: [Reject; 9] = [
        Reject::Truncated,
        Reject::BadMagic,
        Reject::UnterminatedChannel,
        Reject::ChannelTooLong,
        Reject::ChannelNotUtf8,
        Reject::MessageTooLarge,
        Reject::BadFragment,
        Reject::InconsistentFragment,
        Reject::Evicted,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Reject::Truncated => "truncated",
            Reject::BadMagic => "bad_magic",
            Reject::UnterminatedChannel => "unterminated_channel",
            Reject::ChannelTooLong => "channel_too_long",
            Reject::ChannelNotUtf8 => "channel_not_utf8",
            Reject::MessageTooLarge => "message_too_large",
            Reject::BadFragment => "bad_fragment",
            Reject::InconsistentFragment => "inconsistent_fragment",
            Reject::Evicted => "evicted",
        }
    }
}

/// Check a channel name for publishing.
pub fn valid_channel(channel: &str) -> bool {
    !channel.is_empty() && channel.len() <= MAX_CHANNEL_LEN && !channel.contains('\0')
}

/// Split a message into the datagrams liblcm would send for it.
pub fn encode_datagrams(seqno: u32, channel: &str, payload: &[u8]) -> Vec<Vec<u8>> {
    let mut out = Vec::with_capacity(fragment_count(channel.len(), payload.len()));
    let _ = for_each_datagram(seqno, channel, payload, |header, channel, data| {
        let mut p = Vec::with_capacity(header.len() + channel.len() + data.len());
        p.extend_from_slice(header);
        p.extend_from_slice(channel);
        p.extend_from_slice(data);
        out.push(p);
        Ok::<(), std::convert::Infallible>(())
    });
    out
}

/// The datagrams liblcm sends for a message, without copying the payload: `send(header,
/// channel, data)` per datagram, where `channel` is the channel name and its NUL in the first
/// datagram (empty in later fragments) and `data` a slice of the payload. Stops at the first
/// error `send` returns.
pub fn for_each_datagram<E>(
    seqno: u32,
    channel: &str,
    payload: &[u8],
    mut send: impl FnMut(&[u8], &[u8], &[u8]) -> Result<(), E>,
) -> Result<(), E> {
    let mut ch = Vec::with_capacity(channel.len() + 1);
    ch.extend_from_slice(channel.as_bytes());
    ch.push(0);
    let total = ch.len() + payload.len();
    let mut h = [0u8; LONG_HEADER];
    h[4..8].copy_from_slice(&seqno.to_be_bytes());
    if total <= SHORT_MESSAGE_MAX_SIZE {
        h[..4].copy_from_slice(&MAGIC_SHORT.to_be_bytes());
        return send(&h[..SHORT_HEADER], &ch, payload);
    }
    let nfrag = total.div_ceil(FRAGMENT_MAX_PAYLOAD);
    h[..4].copy_from_slice(&MAGIC_LONG.to_be_bytes());
    h[8..12].copy_from_slice(&(payload.len() as u32).to_be_bytes());
    h[18..20].copy_from_slice(&(nfrag as u16).to_be_bytes());
    // Fragment 0 carries the channel and as much payload as fits after it.
    let first = FRAGMENT_MAX_PAYLOAD - ch.len();
    send(&h, &ch, &payload[..first])?;
    let (mut offset, mut no) = (first, 1u16);
    while offset < payload.len() {
        let len = FRAGMENT_MAX_PAYLOAD.min(payload.len() - offset);
        h[12..16].copy_from_slice(&(offset as u32).to_be_bytes());
        h[16..18].copy_from_slice(&no.to_be_bytes());
        send(&h, &[], &payload[offset..offset + len])?;
        offset += len;
        no = no.wrapping_add(1);
    }
    Ok(())
}

/// The number of fragments liblcm uses for a message (1 = a short message).
pub fn fragment_count(channel_len: usize, payload_len: usize) -> usize {
    let total = channel_len + 1 + payload_len;
    if total <= SHORT_MESSAGE_MAX_SIZE {
        1
    } else {
        total.div_ceil(FRAGMENT_MAX_PAYLOAD)
    }
}

/// A parsed datagram.
#[derive(Debug, PartialEq, Eq)]
pub enum Datagram<'a> {
    Short {
        seqno: u32,
        channel: &'a str,
        payload: &'a [u8],
    },
    Fragment(Fragment<'a>),
}

#[derive(Debug, PartialEq, Eq)]
pub struct Fragment<'a> {
    pub seqno: u32,
    pub msg_size: u32,
    pub offset: u32,
    pub no: u16,
    pub count: u16,
    /// Present in fragment 0 only.
    pub channel: Option<&'a str>,
    pub data: &'a [u8],
}

fn split_channel(b: &[u8]) -> Result<(&str, &[u8]), Reject> {
    let nul = b
        .iter()
        .position(|&c| c == 0)
        .ok_or(Reject::UnterminatedChannel)?;
    if nul > MAX_CHANNEL_LEN {
        return Err(Reject::ChannelTooLong);
    }
    let ch = std::str::from_utf8(&b[..nul]).map_err(|_| Reject::ChannelNotUtf8)?;
    Ok((ch, &b[nul + 1..]))
}

fn be32(b: &[u8], at: usize) -> u32 {
    u32::from_be_bytes([b[at], b[at + 1], b[at + 2], b[at + 3]])
}

/// Parse one datagram. Never panics on any input.
pub fn parse_datagram(b: &[u8]) -> Result<Datagram<'_>, Reject> {
    if b.len() < 4 {
        return Err(Reject::Truncated);
    }
    match be32(b, 0) {
        MAGIC_SHORT => {
            if b.len() < SHORT_HEADER {
                return Err(Reject::Truncated);
            }
            let (channel, payload) = split_channel(&b[SHORT_HEADER..])?;
            Ok(Datagram::Short {
                seqno: be32(b, 4),
                channel,
                payload,
            })
        }
        MAGIC_LONG => {
            if b.len() < LONG_HEADER {
                return Err(Reject::Truncated);
            }
            let no = u16::from_be_bytes([b[16], b[17]]);
            let count = u16::from_be_bytes([b[18], b[19]]);
            let (channel, data) = if no == 0 {
                let (c, d) = split_channel(&b[LONG_HEADER..])?;
                (Some(c), d)
            } else {
                (None, &b[LONG_HEADER..])
            };
            let f = Fragment {
                seqno: be32(b, 4),
                msg_size: be32(b, 8),
                offset: be32(b, 12),
                no,
                count,
                channel,
                data,
            };
            if f.count == 0
                || f.no >= f.count
                || (f.no == 0 && f.offset != 0)
                || f.offset as u64 + f.data.len() as u64 > f.msg_size as u64
            {
                return Err(Reject::BadFragment);
            }
            Ok(Datagram::Fragment(f))
        }
        _ => Err(Reject::BadMagic),
    }
}

struct Partial {
    channel: Option<String>,
    msg_size: u32,
    count: u16,
    data: Vec<u8>,
    seen: Vec<bool>,
    nseen: usize,
    bytes: usize,
    stamp: u64,
}

/// Reassembles LC03 fragments into messages, keyed by (sender, sequence number), within a fixed
/// memory budget: when the budget or the number of pending messages would be exceeded, the oldest
/// incomplete messages are evicted (and counted).
pub struct Reassembler {
    max_message: usize,
    budget: usize,
    max_pending: usize,
    used: usize,
    clock: u64,
    pending: HashMap<(SocketAddr, u32), Partial>,
    /// Messages whose channel nobody wants: their remaining fragments are dropped unread.
    ignored: std::collections::VecDeque<(SocketAddr, u32)>,
}

/// How many unwanted messages are remembered (their later fragments are skipped).
const IGNORED_MEMORY: usize = 256;

/// What feeding a fragment produced.
#[derive(Debug, PartialEq, Eq)]
pub enum Assembled {
    /// The message is not complete yet (or the fragment was a duplicate).
    Pending,
    Complete {
        channel: String,
        payload: Vec<u8>,
    },
}

impl Reassembler {
    /// `max_message`: largest message accepted; `budget`: bytes held by all incomplete messages.
    pub fn new(max_message: usize, budget: usize, max_pending: usize) -> Reassembler {
        Reassembler {
            max_message,
            budget: budget.max(max_message),
            max_pending: max_pending.max(1),
            used: 0,
            clock: 0,
            pending: HashMap::new(),
            ignored: std::collections::VecDeque::new(),
        }
    }

    /// Bytes currently held for incomplete messages.
    pub fn memory_used(&self) -> usize {
        self.used
    }

    pub fn pending_count(&self) -> usize {
        self.pending.len()
    }

    fn evict_oldest(&mut self) -> bool {
        let Some(key) = self
            .pending
            .iter()
            .min_by_key(|(_, p)| p.stamp)
            .map(|(k, _)| *k)
        else {
            return false;
        };
        if let Some(p) = self.pending.remove(&key) {
            self.used -= p.bytes;
        }
        true
    }

    /// Feed one fragment. `wanted` tells whether anyone subscribes to a channel (asked when
    /// fragment 0 names it); `evicted` is incremented for every incomplete message dropped.
    pub fn feed(
        &mut self,
        sender: SocketAddr,
        f: &Fragment<'_>,
        wanted: &dyn Fn(&str) -> bool,
        evicted: &mut u64,
    ) -> Result<Assembled, Reject> {
        let size = f.msg_size as usize;
        if size > self.max_message {
            return Err(Reject::MessageTooLarge);
        }
        self.clock += 1;
        let key = (sender, f.seqno);
        if self.ignored.contains(&key) {
            return Ok(Assembled::Pending);
        }
        if let Some(c) = f.channel {
            if !wanted(c) {
                if let Some(p) = self.pending.remove(&key) {
                    self.used -= p.bytes;
                }
                if self.ignored.len() >= IGNORED_MEMORY {
                    self.ignored.pop_front();
                }
                self.ignored.push_back(key);
                return Ok(Assembled::Pending);
            }
        }
        // A sender that moved on to a new sequence number abandons its older partial messages
        // only when memory runs short; keeping them costs nothing until then.
        if let Some(p) = self.pending.get(&key) {
            if p.msg_size != f.msg_size || p.count != f.count {
                // Same key, different message (sequence numbers wrapped or a lying sender).
                if let Some(p) = self.pending.remove(&key) {
                    self.used -= p.bytes;
                }
                *evicted += 1;
                return Err(Reject::InconsistentFragment);
            }
        } else {
            // The count must be the one liblcm would use for this size (checked loosely: the
            // channel length is unknown until fragment 0 arrives).
            let min = size.div_ceil(FRAGMENT_MAX_PAYLOAD).max(1);
            let max = (size + MAX_CHANNEL_LEN + 1)
                .div_ceil(FRAGMENT_MAX_PAYLOAD)
                .max(1);
            if (f.count as usize) < min || (f.count as usize) > max {
                return Err(Reject::BadFragment);
            }
            // liblcm senders transmit all fragments of a message before the next one, so a new
            // message from a sender abandons its incomplete earlier ones (lost fragments).
            let abandoned: Vec<(SocketAddr, u32)> = self
                .pending
                .keys()
                .filter(|(s, _)| *s == sender)
                .copied()
                .collect();
            for k in abandoned {
                if let Some(p) = self.pending.remove(&k) {
                    self.used -= p.bytes;
                    *evicted += 1;
                }
            }
            while self.pending.len() >= self.max_pending || self.used + size > self.budget {
                if !self.evict_oldest() {
                    break;
                }
                *evicted += 1;
            }
            self.used += size;
            self.pending.insert(
                key,
                Partial {
                    channel: None,
                    msg_size: f.msg_size,
                    count: f.count,
                    data: vec![0; size],
                    seen: vec![false; f.count as usize],
                    nseen: 0,
                    bytes: size,
                    stamp: self.clock,
                },
            );
        }
        let Some(p) = self.pending.get_mut(&key) else {
            return Ok(Assembled::Pending);
        };
        p.stamp = self.clock;
        let no = f.no as usize;
        if p.seen[no] {
            return Ok(Assembled::Pending);
        }
        let off = f.offset as usize;
        p.data[off..off + f.data.len()].copy_from_slice(f.data);
        p.seen[no] = true;
        p.nseen += 1;
        if let Some(c) = f.channel {
            p.channel = Some(c.to_string());
        }
        if p.nseen < p.count as usize {
            return Ok(Assembled::Pending);
        }
        let Some(p) = self.pending.remove(&key) else {
            return Ok(Assembled::Pending);
        };
        self.used -= p.bytes;
        match p.channel {
            Some(channel) => Ok(Assembled::Complete {
                channel,
                payload: p.data,
            }),
            None => Err(Reject::BadFragment),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn addr(port: u16) -> SocketAddr {
        SocketAddr::from(([127, 0, 0, 1], port))
    }

    #[test]
    fn short_message_layout() {
        let d = encode_datagrams(7, "AB", &[1, 2, 3]);
        assert_eq!(
            d,
            vec![vec![
                0x4c, 0x43, 0x30, 0x32, 0, 0, 0, 7, b'A', b'B', 0, 1, 2, 3
            ]]
        );
        assert_eq!(
            parse_datagram(&d[0]),
            Ok(Datagram::Short {
                seqno: 7,
                channel: "AB",
                payload: &[1, 2, 3]
            })
        );
    }

    #[test]
    fn fragmentation_matches_liblcm_sizes_and_reassembles_in_any_order() {
        let payload: Vec<u8> = (0..1_000_000u32).map(|i| (i * 7 % 251) as u8).collect();
        let d = encode_datagrams(9, "IMAGE", &payload);
        assert_eq!(d.len(), fragment_count(5, payload.len()));
        assert_eq!(d.len(), (6 + 1_000_000usize).div_ceil(FRAGMENT_MAX_PAYLOAD));
        assert!(d
            .iter()
            .all(|p| p.len() <= LONG_HEADER + FRAGMENT_MAX_PAYLOAD));
        let mut r = Reassembler::new(1 << 24, 1 << 25, 8);
        let mut ev = 0;
        let mut result = None;
        // Reverse order with a duplicate of fragment 3 first.
        for p in std::iter::once(&d[3]).chain(d.iter().rev()) {
            let Datagram::Fragment(f) = parse_datagram(p).unwrap() else {
                panic!()
            };
            if let Assembled::Complete { channel, payload } =
                r.feed(addr(1), &f, &|_| true, &mut ev).unwrap()
            {
                result = Some((channel, payload));
            }
        }
        let (ch, got) = result.unwrap();
        assert_eq!(ch, "IMAGE");
        assert_eq!(got, payload);
        assert_eq!(r.memory_used(), 0);
        assert_eq!(ev, 0);
        // Exactly at the short limit: one datagram; one byte over: two fragments.
        assert_eq!(
            encode_datagrams(0, "C", &vec![0; SHORT_MESSAGE_MAX_SIZE - 2]).len(),
            1
        );
        assert_eq!(
            encode_datagrams(0, "C", &vec![0; SHORT_MESSAGE_MAX_SIZE - 1]).len(),
            2
        );
    }

    #[test]
    fn rejects_lies_with_named_reasons() {
        assert_eq!(parse_datagram(&[0x4c, 0x43]), Err(Reject::Truncated));
        assert_eq!(parse_datagram(b"LC02\0\0\0"), Err(Reject::Truncated));
        assert_eq!(parse_datagram(b"LC01\0\0\0\0A\0"), Err(Reject::BadMagic));
        assert_eq!(
            parse_datagram(b"LC02\0\0\0\0ABC"),
            Err(Reject::UnterminatedChannel)
        );
        let mut long = b"LC02\0\0\0\0".to_vec();
        long.extend(std::iter::repeat_n(b'x', 64));
        long.push(0);
        assert_eq!(parse_datagram(&long), Err(Reject::ChannelTooLong));
        assert_eq!(
            parse_datagram(b"LC02\0\0\0\0\xff\0"),
            Err(Reject::ChannelNotUtf8)
        );
        // Fragment whose data runs past msg_size.
        let mut f = encode_datagrams(1, "C", &vec![5; 200_000]).remove(1);
        f[8..12].copy_from_slice(&10u32.to_be_bytes());
        assert_eq!(parse_datagram(&f), Err(Reject::BadFragment));
        // fragment_no >= count
        let mut f = encode_datagrams(1, "C", &vec![5; 200_000]).remove(1);
        f[16..18].copy_from_slice(&9u16.to_be_bytes());
        assert_eq!(parse_datagram(&f), Err(Reject::BadFragment));
        // A count that does not fit the size.
        let mut f = encode_datagrams(1, "C", &vec![5; 200_000]).remove(1);
        f[18..20].copy_from_slice(&60000u16.to_be_bytes());
        let Datagram::Fragment(fr) = parse_datagram(&f).unwrap() else {
            panic!()
        };
        let mut r = Reassembler::new(1 << 20, 1 << 22, 4);
        assert_eq!(
            r.feed(addr(1), &fr, &|_| true, &mut 0),
            Err(Reject::BadFragment)
        );
        // Over the size limit.
        let big = encode_datagrams(1, "C", &vec![5; 2 << 20]);
        let Datagram::Fragment(fr) = parse_datagram(&big[1]).unwrap() else {
            panic!()
        };
        assert_eq!(
            r.feed(addr(1), &fr, &|_| true, &mut 0),
            Err(Reject::MessageTooLarge)
        );
    }

    #[test]
    fn a_new_message_abandons_the_senders_incomplete_one() {
        let mut r = Reassembler::new(1 << 22, 1 << 23, 8);
        let mut ev = 0;
        let a = encode_datagrams(1, "C", &vec![1; 200_000]);
        let b = encode_datagrams(2, "C", &vec![2; 200_000]);
        let Datagram::Fragment(f) = parse_datagram(&a[0]).unwrap() else {
            panic!()
        };
        r.feed(addr(1), &f, &|_| true, &mut ev).unwrap();
        let mut done = None;
        for p in &b {
            let Datagram::Fragment(f) = parse_datagram(p).unwrap() else {
                panic!()
            };
            if let Assembled::Complete { payload, .. } =
                r.feed(addr(1), &f, &|_| true, &mut ev).unwrap()
            {
                done = Some(payload);
            }
        }
        assert_eq!(done.unwrap(), vec![2; 200_000]);
        assert_eq!((ev, r.pending_count(), r.memory_used()), (1, 0, 0));
    }

    #[test]
    fn fragments_of_unwanted_channels_are_not_reassembled() {
        let mut r = Reassembler::new(1 << 22, 1 << 23, 8);
        let d = encode_datagrams(3, "NOBODY", &vec![1; 500_000]);
        for p in &d {
            let Datagram::Fragment(f) = parse_datagram(p).unwrap() else {
                panic!()
            };
            assert_eq!(
                r.feed(addr(1), &f, &|c| c != "NOBODY", &mut 0),
                Ok(Assembled::Pending)
            );
            assert_eq!(r.memory_used(), 0);
        }
        assert_eq!(r.pending_count(), 0);
    }

    #[test]
    fn memory_stays_bounded_under_many_incomplete_messages() {
        let mut r = Reassembler::new(300_000, 1_000_000, 1000);
        let mut ev = 0;
        for seq in 0..500u32 {
            let d = encode_datagrams(seq, "C", &vec![1; 250_000]);
            let Datagram::Fragment(f) = parse_datagram(&d[1]).unwrap() else {
                panic!()
            };
            assert_eq!(
                r.feed(addr(2 + seq as u16), &f, &|_| true, &mut ev),
                Ok(Assembled::Pending)
            );
            assert!(r.memory_used() <= 1_000_000);
        }
        assert_eq!(r.pending_count(), 4);
        assert_eq!(ev, 496);
        // A complete message still gets through afterwards.
        let d = encode_datagrams(9999, "OK", &vec![3; 250_000]);
        let mut done = false;
        for p in &d {
            let Datagram::Fragment(f) = parse_datagram(p).unwrap() else {
                panic!()
            };
            done |= matches!(
                r.feed(addr(3), &f, &|_| true, &mut ev),
                Ok(Assembled::Complete { .. })
            );
        }
        assert!(done);
    }
}
