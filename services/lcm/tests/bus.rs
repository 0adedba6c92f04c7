//! The bus handle over the in-process and file providers (udpm is covered by the interop tests,
//! which need a private network namespace).
#![allow(clippy::unwrap_used, clippy::expect_used)]

use apprentice_lcm::eventlog::{EventLogReader, EventLogWriter};
use apprentice_lcm::{Lcm, LcmError, RecvError};
use std::time::{Duration, Instant};

fn tmp(name: &str) -> std::path::PathBuf {
    std::env::temp_dir().join(format!("apprentice-lcm-{name}-{}", std::process::id()))
}

#[test]
fn subscriptions_match_whole_channel_names_only() {
    let lcm = Lcm::new("memq://").unwrap();
    let a = lcm.subscribe_raw("POSE", 10).unwrap();
    let b = lcm.subscribe_raw("POSE.*", 10).unwrap();
    for ch in ["POSE", "POSE_LEFT", "MY_POSE"] {
        lcm.publish_raw(ch, ch.as_bytes()).unwrap();
    }
    let names = |s: &apprentice_lcm::Subscription| {
        std::iter::from_fn(|| s.try_recv())
            .map(|m| m.channel)
            .collect::<Vec<_>>()
    };
    assert_eq!(names(&a), ["POSE"]);
    assert_eq!(names(&b), ["POSE", "POSE_LEFT"]);
}

#[test]
fn full_queue_drops_and_counts() {
    let lcm = Lcm::new("memq://").unwrap();
    let s = lcm.subscribe_raw("C", 3).unwrap();
    for i in 0..10u8 {
        lcm.publish_raw("C", &[i]).unwrap();
    }
    assert_eq!(s.queued(), 3);
    assert_eq!(s.dropped(), 7);
    // The oldest are kept (as liblcm does): 0, 1, 2.
    assert_eq!(s.try_recv().unwrap().data[0], 0);
}

#[test]
fn dropping_a_subscription_unsubscribes() {
    let lcm = Lcm::new("memq://").unwrap();
    let s = lcm.subscribe_raw("C", 3).unwrap();
    drop(s);
    lcm.publish_raw("C", b"x").unwrap();
    assert_eq!(lcm.stats().received, 1);
    let s2 = lcm.subscribe_raw("C", 3).unwrap();
    assert!(s2.try_recv().is_none());
}

#[test]
fn bad_channels_and_patterns_are_errors() {
    let lcm = Lcm::new("memq://").unwrap();
    assert!(matches!(
        lcm.publish_raw("", b""),
        Err(LcmError::BadChannel(_))
    ));
    assert!(matches!(
        lcm.publish_raw(&"x".repeat(64), b""),
        Err(LcmError::BadChannel(_))
    ));
    assert!(lcm.publish_raw(&"x".repeat(63), b"").is_ok());
    assert!(matches!(
        lcm.subscribe_raw("(", 1),
        Err(LcmError::BadPattern { .. })
    ));
    assert!(matches!(Lcm::new("bogus://"), Err(LcmError::Url(_))));
}

#[test]
fn named_memq_buses_are_shared_within_the_process_and_usable_from_threads() {
    let a = Lcm::new("memq://shared-test").unwrap();
    let b = Lcm::new("memq://shared-test").unwrap();
    let other = Lcm::new("memq://other-test").unwrap();
    let sb = b.subscribe_raw("T", 1000).unwrap();
    let so = other.subscribe_raw("T", 1000).unwrap();
    let threads: Vec<_> = (0..4)
        .map(|t| {
            let a = a.clone();
            std::thread::spawn(move || {
                for i in 0..100u32 {
                    a.publish_raw("T", &(t * 1000 + i).to_be_bytes()).unwrap();
                }
            })
        })
        .collect();
    for t in threads {
        t.join().unwrap();
    }
    let mut got = Vec::new();
    while let Ok(m) = sb.recv_timeout(Duration::from_millis(50)) {
        got.push(u32::from_be_bytes(m.data[..4].try_into().unwrap()));
    }
    got.sort();
    let mut want: Vec<u32> = (0..4)
        .flat_map(|t| (0..100).map(move |i| t * 1000 + i))
        .collect();
    want.sort();
    assert_eq!(got, want);
    assert!(so.try_recv().is_none());
}

#[test]
fn file_provider_writes_a_log_and_replays_it_with_timing() {
    let path = tmp("file-provider");
    {
        let w = Lcm::new(&format!("file://{}?mode=w", path.display())).unwrap();
        w.publish_raw("A", b"1").unwrap();
        w.publish_raw("B", b"22").unwrap();
        assert!(matches!(
            w.subscribe_raw("A", 1)
                .unwrap()
                .recv_timeout(Duration::ZERO),
            Err(RecvError::Timeout)
        ));
    }
    let ev: Vec<_> = EventLogReader::open(&path)
        .unwrap()
        .map(|e| e.unwrap())
        .collect();
    assert_eq!(
        ev.iter()
            .map(|e| (e.channel.as_str(), e.data.clone()))
            .collect::<Vec<_>>(),
        [("A", b"1".to_vec()), ("B", b"22".to_vec())]
    );

    // Replay a log whose events are 300 ms apart at speed 2: about 150 ms between them.
    let path2 = tmp("file-timing");
    {
        let mut w = EventLogWriter::create(&path2).unwrap();
        w.write(1_000_000, "T", b"a").unwrap();
        w.write(1_300_000, "T", b"b").unwrap();
        w.write(1_300_000, "OTHER", b"c").unwrap();
    }
    let r = Lcm::new(&format!("file://{}?mode=r&speed=2", path2.display())).unwrap();
    let s = r.subscribe_raw("T", 10).unwrap();
    let t0 = Instant::now();
    let a = s.recv_timeout(Duration::from_secs(2)).unwrap();
    let b = s.recv_timeout(Duration::from_secs(2)).unwrap();
    let dt = t0.elapsed();
    assert_eq!(
        (&a.data[..], a.recv_utime, &b.data[..], b.recv_utime),
        (&b"a"[..], 1_000_000, &b"b"[..], 1_300_000)
    );
    assert!(
        dt >= Duration::from_millis(140) && dt < Duration::from_millis(600),
        "{dt:?}"
    );
    assert_eq!(
        s.recv_timeout(Duration::from_secs(1)).unwrap_err(),
        RecvError::Closed
    );
    assert!(matches!(
        r.publish_raw("T", b"x"),
        Err(LcmError::WrongMode(_))
    ));
    let _ = std::fs::remove_file(&path);
    let _ = std::fs::remove_file(&path2);
}

#[test]
fn udpm_refuses_to_open_outside_an_isolated_namespace() {
    if apprentice_lcm::namespace_is_isolated()
        || std::env::var("APPRENTICE_ALLOW_NETWORK_BUS").is_ok()
    {
        return; // this check only means something in a namespace with real interfaces
    }
    match Lcm::new("udpm://239.255.76.67:7667?ttl=0") {
        Err(LcmError::NotIsolated(ifaces)) => assert!(!ifaces.is_empty()),
        other => panic!("expected NotIsolated, got {other:?}"),
    }
}
