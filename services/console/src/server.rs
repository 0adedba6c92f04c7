//! HTTP routes:
//!
//! | route | what |
//! |---|---|
//! | `GET /` , `/app.js` | the page (built at compile time, embedded) |
//! | `GET /api/robot` | the robot: name, URDF text, end effectors, floating base |
//! | `GET /api/snapshot` | the latest message per channel, as the WebSocket sends on connect |
//! | `POST /api/action` | one [`Action`] as JSON; `{"ok": true, "request_id"}` or 400 with the error |
//! | `GET /ws` | the bus as JSON text frames; the page's actions as text frames (`{"id", "action", ...}` answered by `{"reply": {"id", "ok", ...}}`) |
//!
//! When the console has a token (a non-loopback address), every route answers 401 unless the
//! request carries `?token=T`, `Authorization: Bearer T` or the cookie set by an answer to such a
//! request (so the page's own requests for app.js and the WebSocket pass).
use crate::assets;
use crate::bridge::{Action, Bridge};
use axum::extract::ws::{Message as WsMessage, WebSocket, WebSocketUpgrade};
use axum::extract::{Request, State};
use axum::http::{header, StatusCode};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};
use axum::routing::{get, post};
use axum::{Json, Router};
use serde_json::{json, Value};
use std::future::Future;
use std::sync::Arc;
use tokio::sync::broadcast::error::RecvError;

#[derive(Clone)]
struct AppState {
    bridge: Arc<Bridge>,
    token: Option<Arc<str>>,
}

/// The console's routes over `bridge`; `token`: required on every request when set.
pub fn router(bridge: Arc<Bridge>, token: Option<String>) -> Router {
    let st = AppState {
        bridge,
        token: token.map(Into::into),
    };
    Router::new()
        .route("/", get(index))
        .route("/index.html", get(index))
        .route("/app.js", get(app_js))
        .route("/api/robot", get(robot))
        .route("/api/snapshot", get(snapshot))
        .route("/api/action", post(action))
        .route("/ws", get(ws))
        .layer(axum::middleware::from_fn_with_state(
            st.clone(),
            check_token,
        ))
        .with_state(st)
}

/// Serve until `stop` completes.
pub async fn serve(
    listener: tokio::net::TcpListener,
    bridge: Arc<Bridge>,
    token: Option<String>,
    stop: impl Future<Output = ()> + Send + 'static,
) -> std::io::Result<()> {
    axum::serve(listener, router(bridge, token))
        .with_graceful_shutdown(stop)
        .await
}

macro_rules! cookie_name {
    () => {
        "apprentice_console_token"
    };
}

fn query_token(q: &str) -> Option<&str> {
    q.split('&').find_map(|kv| kv.strip_prefix("token="))
}

async fn check_token(State(st): State<AppState>, req: Request, next: Next) -> Response {
    if let Some(expected) = &st.token {
        let from_query = req.uri().query().and_then(query_token);
        let from_header = req
            .headers()
            .get(header::AUTHORIZATION)
            .and_then(|v| v.to_str().ok())
            .and_then(|v| v.strip_prefix("Bearer "));
        let from_cookie = req
            .headers()
            .get_all(header::COOKIE)
            .iter()
            .filter_map(|v| v.to_str().ok())
            .flat_map(|v| v.split(';'))
            .find_map(|kv| kv.trim().strip_prefix(concat!(cookie_name!(), "=")));
        let ok = [from_query, from_header, from_cookie]
            .into_iter()
            .flatten()
            .any(|t| crate::access::token_matches(expected, t));
        if !ok {
            return (
                StatusCode::UNAUTHORIZED,
                "this console needs the token printed at its start-up: ?token=T or Authorization: Bearer T\n",
            )
                .into_response();
        }
    }
    let mut resp = next.run(req).await;
    // The page's own requests (app.js, the WebSocket) then carry the token as a cookie.
    if let Some(t) = &st.token {
        let c = format!("{}={t}; HttpOnly; SameSite=Strict; Path=/", cookie_name!());
        if let Ok(v) = header::HeaderValue::from_str(&c) {
            resp.headers_mut().insert(header::SET_COOKIE, v);
        }
    }
    resp
}

async fn index() -> impl IntoResponse {
    (
        [(header::CONTENT_TYPE, "text/html; charset=utf-8")],
        assets::INDEX_HTML,
    )
}

async fn app_js() -> impl IntoResponse {
    (
        [(header::CONTENT_TYPE, "text/javascript; charset=utf-8")],
        assets::APP_JS,
    )
}

async fn robot(State(st): State<AppState>) -> impl IntoResponse {
    Json(st.bridge.robot().clone())
}

async fn snapshot(State(st): State<AppState>) -> impl IntoResponse {
    let items: Vec<Value> = st
        .bridge
        .snapshot()
        .iter()
        .filter_map(|t| serde_json::from_str(t).ok())
        .collect();
    Json(Value::Array(items))
}

fn run_action(bridge: &Bridge, v: Value) -> Value {
    match serde_json::from_value::<Action>(v) {
        Err(e) => json!({"ok": false, "error": format!("not an action: {e}")}),
        Ok(a) => match bridge.act(&a) {
            Ok(id) => json!({"ok": true, "request_id": id}),
            Err(e) => json!({"ok": false, "error": e.to_string()}),
        },
    }
}

async fn action(State(st): State<AppState>, Json(v): Json<Value>) -> Response {
    let r = run_action(&st.bridge, v);
    let code = if r["ok"] == true {
        StatusCode::OK
    } else {
        StatusCode::BAD_REQUEST
    };
    (code, Json(r)).into_response()
}

async fn ws(State(st): State<AppState>, up: WebSocketUpgrade) -> Response {
    up.on_upgrade(move |socket| session(socket, st.bridge))
}

async fn session(mut socket: WebSocket, bridge: Arc<Bridge>) {
    let mut rx = bridge.subscribe();
    for t in bridge.snapshot() {
        if socket
            .send(WsMessage::Text(t.to_string().into()))
            .await
            .is_err()
        {
            return;
        }
    }
    loop {
        tokio::select! {
            m = rx.recv() => match m {
                Ok(t) => {
                    if socket.send(WsMessage::Text(t.to_string().into())).await.is_err() {
                        return;
                    }
                }
                Err(RecvError::Lagged(n)) => {
                    // A slow page missed n messages: send the latest of every channel again, so
                    // that what it shows (executor state, robot, plans) is current.
                    let note = json!({"lagged": n}).to_string();
                    if socket.send(WsMessage::Text(note.into())).await.is_err() {
                        return;
                    }
                    for t in bridge.snapshot() {
                        if socket.send(WsMessage::Text(t.to_string().into())).await.is_err() {
                            return;
                        }
                    }
                }
                Err(RecvError::Closed) => return,
            },
            m = socket.recv() => match m {
                Some(Ok(WsMessage::Text(t))) => {
                    let reply = match serde_json::from_str::<Value>(t.as_str()) {
                        Ok(mut v) => {
                            let id = v.as_object_mut().and_then(|o| o.remove("id")).unwrap_or(Value::Null);
                            let mut r = run_action(&bridge, v);
                            r["id"] = id;
                            r
                        }
                        Err(e) => json!({"ok": false, "error": format!("not JSON: {e}")}),
                    };
                    let text = json!({"reply": reply}).to_string();
                    if socket.send(WsMessage::Text(text.into())).await.is_err() {
                        return;
                    }
                }
                Some(Ok(WsMessage::Close(_))) | None | Some(Err(_)) => return,
                Some(Ok(_)) => {}
            },
        }
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_token_is_read_from_the_query() {
        assert_eq!(super::query_token("a=1&token=abc"), Some("abc"));
        assert_eq!(super::query_token("tokens=abc"), None);
    }
}
