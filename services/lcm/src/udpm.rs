//! UDP multicast provider, wire-compatible with liblcm's `udpm`.

use crate::bus::{now_utime, Dispatcher, LcmError};
use crate::packet::{self, Assembled, Datagram, Reassembler};
use socket2::{Domain, Protocol, Socket, Type};
use std::net::{Ipv4Addr, SocketAddr, SocketAddrV4, UdpSocket};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::Duration;

/// Largest message accepted from the network.
pub const MAX_MESSAGE_SIZE: usize = 64 << 20;
/// Memory held by incomplete fragmented messages, all senders together.
pub const REASSEMBLY_BUDGET: usize = 128 << 20;
/// Receive buffer requested when the URL gives no `recv_buf_size`.
pub const DEFAULT_RECV_BUF: usize = 8 << 20;
/// Incomplete fragmented messages kept at once (liblcm keeps 1000).
pub const MAX_PENDING: usize = 1000;

/// Names of the network interfaces of the current namespace (from /proc/net/dev, which is
/// per-namespace, unlike /sys/class/net).
pub fn interfaces() -> Vec<String> {
    std::fs::read_to_string("/proc/net/dev")
        .unwrap_or_default()
        .lines()
        .skip(2)
        .filter_map(|l| l.split(':').next().map(|s| s.trim().to_string()))
        .filter(|s| !s.is_empty())
        .collect()
}

/// True when this network namespace holds only `lo`: multicast cannot leave the machine.
pub fn namespace_is_isolated() -> bool {
    interfaces().iter().all(|i| i == "lo")
}

pub(crate) struct Udpm {
    send: UdpSocket,
    dest: SocketAddr,
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
}

fn sock_err(what: &'static str) -> impl FnOnce(std::io::Error) -> LcmError {
    move |source| LcmError::Socket { what, source }
}

impl Udpm {
    pub(crate) fn open(
        group: Ipv4Addr,
        port: u16,
        ttl: u32,
        recv_buf_size: Option<usize>,
        dispatcher: Arc<Dispatcher>,
    ) -> Result<Udpm, LcmError> {
        if !namespace_is_isolated()
            && std::env::var("APPRENTICE_ALLOW_NETWORK_BUS").as_deref() != Ok("1")
        {
            let real: Vec<String> = interfaces().into_iter().filter(|i| i != "lo").collect();
            return Err(LcmError::NotIsolated(real.join(", ")));
        }
        let send = Socket::new(Domain::IPV4, Type::DGRAM, Some(Protocol::UDP))
            .map_err(sock_err("send socket"))?;
        send.set_multicast_ttl_v4(ttl)
            .map_err(sock_err("IP_MULTICAST_TTL"))?;
        send.set_multicast_loop_v4(true)
            .map_err(sock_err("IP_MULTICAST_LOOP"))?;
        let send: UdpSocket = send.into();

        let recv = Socket::new(Domain::IPV4, Type::DGRAM, Some(Protocol::UDP))
            .map_err(sock_err("recv socket"))?;
        recv.set_reuse_address(true)
            .map_err(sock_err("SO_REUSEADDR"))?;
        #[cfg(unix)]
        recv.set_reuse_port(true)
            .map_err(sock_err("SO_REUSEPORT"))?;
        // Unlike liblcm, ask for a buffer that holds a few megabytes of fragments by default (the
        // kernel caps it at net.core.rmem_max); the kernel default drops bursts over ~200 KB.
        recv.set_recv_buffer_size(recv_buf_size.unwrap_or(DEFAULT_RECV_BUF))
            .map_err(sock_err("SO_RCVBUF"))?;
        recv.bind(&SocketAddr::V4(SocketAddrV4::new(Ipv4Addr::UNSPECIFIED, port)).into())
            .map_err(sock_err("bind"))?;
        recv.join_multicast_v4(&group, &Ipv4Addr::UNSPECIFIED)
            .map_err(sock_err("IP_ADD_MEMBERSHIP"))?;
        recv.set_read_timeout(Some(Duration::from_millis(50)))
            .map_err(sock_err("SO_RCVTIMEO"))?;
        let recv: UdpSocket = recv.into();

        let stop = Arc::new(AtomicBool::new(false));
        let stop2 = stop.clone();
        let thread = std::thread::Builder::new()
            .name(format!("lcm-udpm-{port}"))
            .spawn(move || receive_loop(recv, dispatcher, stop2))
            .map_err(sock_err("spawn receive thread"))?;
        Ok(Udpm {
            send,
            dest: SocketAddr::V4(SocketAddrV4::new(group, port)),
            stop,
            thread: Some(thread),
        })
    }

    pub(crate) fn publish(&self, seqno: u32, channel: &str, data: &[u8]) -> Result<(), LcmError> {
        let n = packet::fragment_count(channel.len(), data.len());
        if n > u16::MAX as usize {
            return Err(LcmError::TooLarge {
                size: data.len(),
                max: u16::MAX as usize * packet::FRAGMENT_MAX_PAYLOAD,
            });
        }
        for d in packet::encode_datagrams(seqno, channel, data) {
            self.send
                .send_to(&d, self.dest)
                .map_err(sock_err("sendto"))?;
        }
        Ok(())
    }

    pub(crate) fn stop(&mut self) {
        self.stop.store(true, Ordering::SeqCst);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

fn receive_loop(sock: UdpSocket, dispatcher: Arc<Dispatcher>, stop: Arc<AtomicBool>) {
    let mut buf = vec![0u8; 65536];
    let mut reasm = Reassembler::new(MAX_MESSAGE_SIZE, REASSEMBLY_BUDGET, MAX_PENDING);
    while !stop.load(Ordering::Relaxed) {
        let (n, from) = match sock.recv_from(&mut buf) {
            Ok(x) => x,
            Err(e)
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock
                        | std::io::ErrorKind::TimedOut
                        | std::io::ErrorKind::Interrupted
                ) =>
            {
                continue
            }
            Err(e) => {
                log::warn!("LCM receive error: {e}");
                std::thread::sleep(Duration::from_millis(10));
                continue;
            }
        };
        let t = now_utime();
        match packet::parse_datagram(&buf[..n]) {
            Ok(Datagram::Short {
                channel, payload, ..
            }) => dispatcher.deliver(channel, Arc::from(payload), t),
            Ok(Datagram::Fragment(f)) => {
                let mut evicted = 0;
                match reasm.feed(from, &f, &mut evicted) {
                    Ok(Assembled::Complete { channel, payload }) => {
                        dispatcher.deliver(&channel, Arc::from(payload), t)
                    }
                    Ok(Assembled::Pending) => {}
                    Err(r) => dispatcher.reject(r),
                }
                for _ in 0..evicted {
                    dispatcher.reject(packet::Reject::Evicted);
                }
            }
            Err(r) => dispatcher.reject(r),
        }
    }
}
