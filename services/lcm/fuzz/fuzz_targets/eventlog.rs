#![no_main]
//! Reading arbitrary bytes as an event log never panics and terminates.
use apprentice_lcm::eventlog::EventLogReader;
use libfuzzer_sys::fuzz_target;
use std::io::Cursor;

fuzz_target!(|data: &[u8]| {
    let mut r = EventLogReader::new("fuzz".into(), Cursor::new(data.to_vec()), data.len() as u64);
    let mut n = 0;
    while let Ok(Some(_)) = r.next_event() {
        n += 1;
        assert!(n <= data.len());
    }
});
