#![no_main]
//! Any sequence of datagrams: parsing never panics, reassembly stays within its budget.
use apprentice_lcm::packet::{parse_datagram, Datagram, Reassembler};
use libfuzzer_sys::fuzz_target;
use std::net::SocketAddr;

fuzz_target!(|data: &[u8]| {
    let mut r = Reassembler::new(1 << 20, 4 << 20, 16);
    let mut evicted = 0;
    // Split the input into datagrams at 0xFF 0xFE markers, sender chosen by the first byte.
    for chunk in data.split(|&b| b == 0xFE) {
        let sender = SocketAddr::from(([127, 0, 0, 1], chunk.first().copied().unwrap_or(0) as u16 % 4));
        if let Ok(Datagram::Fragment(f)) = parse_datagram(chunk) {
            let _ = r.feed(sender, &f, &|c| !c.starts_with('X'), &mut evicted);
        }
        assert!(r.memory_used() <= 4 << 20);
    }
});
