#![no_main]
//! Decoding arbitrary bytes as every generated type (and converting the result to JSON and back)
//! never panics. (Re-encoding may fail: JSON has no NaN, so a decoded NaN comes back as null.)
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    for t in apprentice_lcmtypes::TYPES {
        let mut bytes = t.fingerprint.to_be_bytes().to_vec();
        bytes.extend_from_slice(data);
        if let Ok(v) = (t.decode_json)(&bytes) {
            let _ = (t.encode_json)(v);
        }
    }
});
