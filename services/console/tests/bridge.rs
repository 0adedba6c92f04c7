//! The console's server against an in-process bus (memq): bus messages reach a WebSocket as JSON,
//! the page's actions reach the bus as the command line's messages, approvals are checked, and a
//! console with a token refuses requests without it.
#![allow(clippy::unwrap_used, clippy::expect_used)]
use apprentice_console::bridge::Bridge;
use apprentice_console::server;
use apprentice_lcm::Lcm;
use apprentice_lcmtypes::apprentice::{exec_control_t, plan_t, sequencer_command_t};
use apprentice_lcmtypes::channels;
use apprentice_service::{ManualClock, ServiceStats, Shutdown};
use futures_util::{SinkExt, StreamExt};
use serde_json::{json, Value};
use std::io::{Read, Write};
use std::sync::Arc;
use std::time::Duration;
use tokio_tungstenite::tungstenite::Message;

struct Console {
    lcm: Lcm,
    addr: std::net::SocketAddr,
    shutdown: Shutdown,
}

impl Drop for Console {
    fn drop(&mut self) {
        self.shutdown.request();
    }
}

async fn console(bus: &str, token: Option<&str>) -> Console {
    let lcm = Lcm::new(&format!("memq://{bus}")).unwrap();
    let shutdown = Shutdown::manual();
    let bridge = Bridge::new(
        lcm.clone(),
        Arc::new(ManualClock::new(1_000_000)),
        Arc::new(ServiceStats::default()),
        "tester",
        json!({"name": "r"}),
    );
    bridge.start(&shutdown).unwrap();
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let addr = listener.local_addr().unwrap();
    let sd = shutdown.clone();
    tokio::spawn(server::serve(
        listener,
        bridge,
        token.map(String::from),
        async move {
            while !sd.requested() {
                tokio::time::sleep(Duration::from_millis(20)).await;
            }
        },
    ));
    Console {
        lcm,
        addr,
        shutdown,
    }
}

/// The status code of a plain HTTP request (blocking client on its own thread).
async fn http(addr: std::net::SocketAddr, req: String) -> (u16, String) {
    tokio::task::spawn_blocking(move || {
        let mut s = std::net::TcpStream::connect(addr).unwrap();
        s.write_all(req.as_bytes()).unwrap();
        let mut out = String::new();
        s.read_to_string(&mut out).unwrap();
        let code = out[9..12].parse().unwrap();
        (code, out)
    })
    .await
    .unwrap()
}

fn get(path: &str, extra: &str) -> String {
    format!("GET {path} HTTP/1.1\r\nHost: x\r\nConnection: close\r\n{extra}\r\n")
}

fn plan(id: &str, status: i8) -> plan_t {
    plan_t {
        utime: 5,
        request_id: format!("req-{id}"),
        status,
        plan_id: id.into(),
        robot: "r".into(),
        num_joints: 1,
        joint_names: vec!["j1".into()],
        num_knots: 2,
        q: vec![vec![0.0], vec![0.5]],
        t: vec![0.0, 1.0],
        report_json: r#"{"constraints":[{"name":"reach","residual_m":0.001}]}"#.into(),
        ..Default::default()
    }
}

type Ws =
    tokio_tungstenite::WebSocketStream<tokio_tungstenite::MaybeTlsStream<tokio::net::TcpStream>>;

/// Next text frame for which `pick` is true (within 5 s).
async fn next_where(ws: &mut Ws, pick: impl Fn(&Value) -> bool) -> Value {
    let deadline = tokio::time::Instant::now() + Duration::from_secs(5);
    loop {
        let m = tokio::time::timeout_at(deadline, ws.next())
            .await
            .expect("no matching frame within 5 s")
            .unwrap()
            .unwrap();
        if let Message::Text(t) = m {
            let v: Value = serde_json::from_str(t.as_str()).unwrap();
            if pick(&v) {
                return v;
            }
        }
    }
}

async fn send(ws: &mut Ws, v: Value) {
    ws.send(Message::Text(v.to_string().into())).await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn plans_reach_the_page_with_their_digest_and_approvals_are_checked() {
    let c = console("console-approve", None).await;
    let approvals = c.lcm.subscribe_on(channels::PLAN_APPROVAL, 10).unwrap();
    let (mut ws, _) = tokio_tungstenite::connect_async(format!("ws://{}/ws", c.addr))
        .await
        .unwrap();
    tokio::time::sleep(Duration::from_millis(200)).await;
    let solved = plan("p-1", plan_t::STATUS_SOLVED);
    let unsolved = plan("p-2", plan_t::STATUS_INFEASIBLE);
    c.lcm.publish_on(channels::PLAN, &solved).unwrap();
    c.lcm.publish_on(channels::PLAN, &unsolved).unwrap();
    let digest = apprentice_service::plan_digest(&solved).unwrap();
    let v = next_where(&mut ws, |v| {
        v["channel"] == "PLAN" && v["msg"]["plan_id"] == "p-1"
    })
    .await;
    assert_eq!(v["type"], "apprentice.plan_t");
    assert_eq!(v["digest"], digest.as_str());
    assert_eq!(v["status_name"], "solved");
    assert_eq!(v["msg"]["q"], json!([[0.0], [0.5]]));
    assert_eq!(v["report"]["constraints"][0]["residual_m"], 0.001);
    let v2 = next_where(&mut ws, |v| v["msg"]["plan_id"] == "p-2").await;
    assert_eq!(v2["status_name"], "infeasible");
    let digest2 = v2["digest"].as_str().unwrap().to_string();

    // a wrong digest: refused here, nothing on the bus
    send(
        &mut ws,
        json!({"id": 1, "action": "approve", "plan_id": "p-1", "digest": "00"}),
    )
    .await;
    let r = next_where(&mut ws, |v| v["reply"]["id"] == 1).await;
    assert_eq!(r["reply"]["ok"], false);
    assert!(
        r["reply"]["error"]
            .as_str()
            .unwrap()
            .contains("is not the previewed plan's"),
        "{r}"
    );
    // an unknown plan
    send(
        &mut ws,
        json!({"id": 2, "action": "approve", "plan_id": "p-9", "digest": digest}),
    )
    .await;
    let r = next_where(&mut ws, |v| v["reply"]["id"] == 2).await;
    assert!(
        r["reply"]["error"]
            .as_str()
            .unwrap()
            .starts_with("unknown plan p-9"),
        "{r}"
    );
    // an unsolved plan without, then with the override
    send(
        &mut ws,
        json!({"id": 3, "action": "approve", "plan_id": "p-2", "digest": digest2}),
    )
    .await;
    let r = next_where(&mut ws, |v| v["reply"]["id"] == 3).await;
    assert!(
        r["reply"]["error"]
            .as_str()
            .unwrap()
            .contains("needs the explicit override"),
        "{r}"
    );
    assert!(approvals.recv_timeout(Duration::from_millis(200)).is_err());
    send(&mut ws, json!({"id": 4, "action": "approve", "plan_id": "p-2", "digest": digest2, "override_unsolved": true})).await;
    let r = next_where(&mut ws, |v| v["reply"]["id"] == 4).await;
    assert_eq!(r["reply"]["ok"], true, "{r}");
    let a = approvals.recv_timeout(Duration::from_secs(2)).unwrap().msg;
    assert_eq!(
        (a.plan_id.as_str(), a.plan_digest.as_str(), a.approve),
        ("p-2", digest2.as_str(), true)
    );
    assert_eq!(a.operator_name, "tester");
    assert_eq!(a.header.sender, "console");
    assert_eq!(
        a.header.request_id,
        r["reply"]["request_id"].as_str().unwrap()
    );
    // the correct digest of a solved plan
    send(
        &mut ws,
        json!({"id": 5, "action": "approve", "plan_id": "p-1", "digest": digest}),
    )
    .await;
    assert_eq!(
        next_where(&mut ws, |v| v["reply"]["id"] == 5).await["reply"]["ok"],
        true
    );
    let a = approvals.recv_timeout(Duration::from_secs(2)).unwrap().msg;
    assert_eq!(
        (a.plan_id.as_str(), a.plan_digest.as_str()),
        ("p-1", digest.as_str())
    );
    // a rejection needs no digest
    send(
        &mut ws,
        json!({"id": 6, "action": "reject", "plan_id": "p-1"}),
    )
    .await;
    assert_eq!(
        next_where(&mut ws, |v| v["reply"]["id"] == 6).await["reply"]["ok"],
        true
    );
    let a = approvals.recv_timeout(Duration::from_secs(2)).unwrap().msg;
    assert_eq!((a.plan_id.as_str(), a.approve), ("p-1", false));
    // an unknown action
    send(&mut ws, json!({"id": 7, "action": "launch"})).await;
    let r = next_where(&mut ws, |v| v["reply"]["id"] == 7).await;
    assert!(
        r["reply"]["error"]
            .as_str()
            .unwrap()
            .starts_with("not an action"),
        "{r}"
    );

    // a page that connects later gets both plans at once
    let (mut late, _) = tokio_tungstenite::connect_async(format!("ws://{}/ws", c.addr))
        .await
        .unwrap();
    next_where(&mut late, |v| v["msg"]["plan_id"] == "p-1").await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn stop_nudge_and_sequencer_commands_go_on_the_bus() {
    let c = console("console-control", None).await;
    let controls = c.lcm.subscribe_on(channels::EXEC_CONTROL, 10).unwrap();
    let commands = c.lcm.subscribe_on(channels::SEQUENCER_COMMAND, 10).unwrap();
    let post = |body: Value| {
        let b = body.to_string();
        format!(
            "POST /api/action HTTP/1.1\r\nHost: x\r\nConnection: close\r\nContent-Type: application/json\r\nContent-Length: {}\r\n\r\n{b}",
            b.len()
        )
    };
    let (code, body) = http(c.addr, post(json!({"action": "stop"}))).await;
    assert_eq!(code, 200, "{body}");
    assert_eq!(
        controls
            .recv_timeout(Duration::from_secs(2))
            .unwrap()
            .msg
            .command,
        exec_control_t::STOP
    );
    let (code, _) = http(c.addr, post(json!({"action": "clear_stop"}))).await;
    assert_eq!(code, 200);
    assert_eq!(
        controls
            .recv_timeout(Duration::from_secs(2))
            .unwrap()
            .msg
            .command,
        exec_control_t::CLEAR_STOP
    );
    let (code, _) = http(
        c.addr,
        post(json!({"action": "nudge", "effector": "left", "displacement": [0.0, 0.02, -0.01]})),
    )
    .await;
    assert_eq!(code, 200);
    let n = commands.recv_timeout(Duration::from_secs(2)).unwrap().msg;
    assert_eq!(
        (n.command, n.effector.as_str(), n.displacement.clone()),
        (sequencer_command_t::NUDGE, "left", vec![0.0, 0.02, -0.01])
    );
    // without rotation and frame: none, in the base frame
    assert_eq!(
        (n.rotation.clone(), n.nudge_frame),
        (vec![0.0; 3], sequencer_command_t::FRAME_BASE)
    );
    let (code, body) = http(
        c.addr,
        post(json!({"action": "nudge", "effector": "left", "displacement": [0.0, 0.5, 0.0]})),
    )
    .await;
    assert_eq!(code, 400);
    assert!(body.contains("at most 0.25 m"), "{body}");
    // a rotation nudge in the tool frame: roll 0.1 rad
    let (code, _) = http(
        c.addr,
        post(
            json!({"action": "nudge", "effector": "right", "displacement": [0.0, 0.0, 0.0],
                    "rotation": [0.1, 0.0, 0.0], "frame": "tool"}),
        ),
    )
    .await;
    assert_eq!(code, 200);
    let n = commands.recv_timeout(Duration::from_secs(2)).unwrap().msg;
    assert_eq!(
        (
            n.command,
            n.effector.as_str(),
            n.rotation.clone(),
            n.nudge_frame
        ),
        (
            sequencer_command_t::NUDGE,
            "right",
            vec![0.1, 0.0, 0.0],
            sequencer_command_t::FRAME_TOOL
        )
    );
    let (code, body) = http(
        c.addr,
        post(
            json!({"action": "nudge", "effector": "right", "displacement": [0.0, 0.0, 0.0],
                    "rotation": [0.0, 0.0, 0.9]}),
        ),
    )
    .await;
    assert_eq!(code, 400);
    assert!(body.contains("rotation 0.9 rad"), "{body}");
    let (code, body) = http(
        c.addr,
        post(
            json!({"action": "nudge", "effector": "right", "displacement": [0.0, 0.0, 0.0],
                    "frame": "world"}),
        ),
    )
    .await;
    assert_eq!(code, 400, "{body}");
    let (code, body) = http(
        c.addr,
        post(json!({"action": "sequencer", "command": "jump"})),
    )
    .await;
    assert_eq!(code, 400);
    assert!(body.contains("one of start, retry, skip, abort"), "{body}");
    let (code, _) = http(
        c.addr,
        post(json!({"action": "sequencer", "command": "skip"})),
    )
    .await;
    assert_eq!(code, 200);
    assert_eq!(
        commands
            .recv_timeout(Duration::from_secs(2))
            .unwrap()
            .msg
            .command,
        sequencer_command_t::SKIP
    );
    assert!(commands.recv_timeout(Duration::from_millis(100)).is_err());

    // the page asks the KB for a task model by name
    let fetches = c.lcm.subscribe_on(channels::KB_TASK_FETCH, 10).unwrap();
    let (code, body) = http(
        c.addr,
        post(json!({"action": "fetch_task", "name": "pick-drop"})),
    )
    .await;
    assert_eq!(code, 200, "{body}");
    let f = fetches.recv_timeout(Duration::from_secs(2)).unwrap().msg;
    assert_eq!(
        (f.task_name.as_str(), f.header.sender.as_str()),
        ("pick-drop", "console")
    );
    let (code, body) = http(c.addr, post(json!({"action": "fetch_task", "name": " "}))).await;
    assert_eq!(code, 400);
    assert!(body.contains("no task name"), "{body}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_console_with_a_token_refuses_requests_without_it() {
    let c = console("console-token", Some("s3cret")).await;
    let (code, body) = http(c.addr, get("/", "")).await;
    assert_eq!(code, 401);
    assert!(body.contains("token printed at its start-up"));
    assert_eq!(http(c.addr, get("/api/robot?token=wrong", "")).await.0, 401);
    assert_eq!(
        http(c.addr, get("/api/robot", "Authorization: Bearer wrong\r\n"))
            .await
            .0,
        401
    );
    let (code, body) = http(c.addr, get("/api/robot?token=s3cret", "")).await;
    assert_eq!(code, 200, "{body}");
    assert!(body.ends_with(r#"{"name":"r"}"#), "{body}");
    assert!(
        body.to_ascii_lowercase()
            .contains("set-cookie: apprentice_console_token=s3cret;"),
        "{body}"
    );
    let cookie = |v: &str| format!("Cookie: a=b; apprentice_console_token={v}\r\n");
    assert_eq!(http(c.addr, get("/app.js", &cookie("s3cret"))).await.0, 200);
    assert_eq!(http(c.addr, get("/app.js", &cookie("nope"))).await.0, 401);
    assert_eq!(
        http(c.addr, get("/", "Authorization: Bearer s3cret\r\n"))
            .await
            .0,
        200
    );
    assert!(
        tokio_tungstenite::connect_async(format!("ws://{}/ws", c.addr))
            .await
            .is_err()
    );
    assert!(
        tokio_tungstenite::connect_async(format!("ws://{}/ws?token=s3cret", c.addr))
            .await
            .is_ok()
    );
    // without a token the same routes answer
    let open = console("console-open", None).await;
    let (code, body) = http(open.addr, get("/", "")).await;
    assert_eq!(code, 200);
    assert!(body.contains("<script src=\"app.js\">"));
}
