//! `apprentice kb remote ...`: the KB operations through the running `apprentice-kb` service.
use anyhow::{bail, Context};
use apprentice_lcm::{Lcm, RecvError};
use apprentice_lcmtypes::apprentice::{
    error_reply_t, kb_delete_t, kb_demo_t, kb_fetch_task_t, kb_learn_entry_t, kb_learn_task_t,
    kb_query_t, request_header_t,
};
use apprentice_lcmtypes::channels;
use apprentice_service::{BusArgs, Clock, RequestIds, SystemClock};
use serde_json::{json, Value};
use std::path::PathBuf;
use std::time::{Duration, Instant};

#[derive(clap::Args)]
pub struct Args {
    #[command(flatten)]
    bus: BusArgs,
    /// Seconds to wait for the reply.
    #[arg(long, default_value_t = 30.0)]
    timeout: f64,
    #[command(subcommand)]
    command: Cmd,
}

#[derive(clap::Subcommand)]
enum Cmd {
    /// Submit demonstrations (JSON files, one Demonstration each). The KB refuses a demo whose id
    /// is stored already (ALREADY_EXISTS, code 8) unless --replace is given.
    Submit {
        /// Replace a stored demo of the same id: a KB_DELETE of that id (a missing one is fine)
        /// before the KB_DEMO. Two requests, not one transaction.
        #[arg(long)]
        replace: bool,
        files: Vec<PathBuf>,
    },
    /// Learn the entry for (object type, mode) from the stored demos.
    LearnEntry {
        object_type: String,
        mode: String,
        #[arg(long, default_value_t = 0)]
        seed: i64,
    },
    /// List demos, entries or tasks (kind: demo | entry | task); entries and a named task come
    /// back whole.
    Query {
        kind: String,
        filter: Option<String>,
    },
    /// Learn a task model from one stored demo.
    LearnTask {
        demo_id: String,
        #[arg(long)]
        name: Option<String>,
    },
    /// Fetch a stored task model.
    FetchTask { name: String },
    /// Delete a stored record.
    Delete { kind: String, key: String },
}

fn kind(k: &str) -> anyhow::Result<i8> {
    Ok(match k {
        "demo" => kb_query_t::KIND_DEMO,
        "entry" => kb_query_t::KIND_ENTRY,
        "task" => kb_query_t::KIND_TASK,
        _ => bail!("kind must be demo, entry or task, not '{k}'"),
    })
}

struct Client {
    lcm: Lcm,
    ids: RequestIds,
    timeout: Duration,
    replies: apprentice_lcm::TypedSubscription<apprentice_lcmtypes::apprentice::kb_reply_t>,
    models: apprentice_lcm::TypedSubscription<apprentice_lcmtypes::apprentice::kb_task_model_t>,
    errors: apprentice_lcm::TypedSubscription<apprentice_lcmtypes::apprentice::error_reply_t>,
}

impl Client {
    fn header(&self) -> request_header_t {
        request_header_t {
            utime: SystemClock.now_utime(),
            request_id: self.ids.next_id(),
            sender: "apprentice-cli".into(),
            timeout_us: self.timeout.as_micros() as i64,
        }
    }

    /// Wait for the reply (or error reply) that echoes `id`.
    fn wait(&self, id: &str) -> anyhow::Result<Value> {
        match self.wait_reply(id)? {
            Ok(v) => Ok(v),
            Err((code, message)) => bail!("kb refused request {id} (code {code}): {message}"),
        }
    }

    /// Wait for the reply that echoes `id`: its content, or an error reply's (code, message).
    fn wait_reply(&self, id: &str) -> anyhow::Result<Result<Value, (i32, String)>> {
        let deadline = Instant::now() + self.timeout;
        while Instant::now() < deadline {
            let step = Duration::from_millis(20);
            match self.replies.recv_timeout(step) {
                Ok(r) if r.msg.request_id == id => {
                    let items: Vec<Value> = r
                        .msg
                        .items_json
                        .iter()
                        .map(|s| serde_json::from_str(s).unwrap_or(Value::Null))
                        .collect();
                    return Ok(Ok(json!({"keys": r.msg.keys, "items": items})));
                }
                Ok(_) | Err(RecvError::Timeout) => {}
                Err(RecvError::Closed) => bail!("bus closed"),
            }
            if let Ok(m) = self.models.recv_timeout(Duration::ZERO) {
                if m.msg.request_id == id {
                    let model: Value =
                        serde_json::from_str(&m.msg.model_json).context("task model JSON")?;
                    return Ok(Ok(json!({"name": m.msg.name, "model": model})));
                }
            }
            if let Ok(e) = self.errors.recv_timeout(Duration::ZERO) {
                if e.msg.request_id == id {
                    return Ok(Err((e.msg.code, e.msg.message)));
                }
            }
        }
        bail!(
            "no reply to {id} within {:?}: is apprentice-kb running on this bus?",
            self.timeout
        )
    }
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let lcm = args.bus.open()?;
    let c = Client {
        replies: lcm.subscribe_on(channels::KB_REPLY, 100)?,
        models: lcm.subscribe_on(channels::KB_TASK_MODEL, 10)?,
        errors: lcm.subscribe_on(channels::ERROR_REPLY, 100)?,
        ids: RequestIds::new("cli"),
        timeout: Duration::from_secs_f64(args.timeout.max(0.0)),
        lcm,
    };
    let out = match args.command {
        Cmd::Submit { replace, files } => {
            let mut ids = Vec::new();
            for f in files {
                let demo_json = std::fs::read_to_string(&f)
                    .with_context(|| format!("reading {}", f.display()))?;
                if replace {
                    let demo: Value = serde_json::from_str(&demo_json)
                        .with_context(|| format!("reading {}", f.display()))?;
                    let key = demo["id"]
                        .as_str()
                        .with_context(|| format!("{}: no string \"id\"", f.display()))?
                        .to_string();
                    let header = c.header();
                    let id = header.request_id.clone();
                    c.lcm.publish_on(
                        channels::KB_DELETE,
                        &kb_delete_t {
                            header,
                            kind: kb_query_t::KIND_DEMO,
                            key,
                        },
                    )?;
                    match c.wait_reply(&id)? {
                        Ok(_) => {}
                        Err((code, _)) if code == error_reply_t::CODE_NOT_FOUND => {}
                        Err((code, message)) => {
                            bail!("kb refused request {id} (code {code}): {message}")
                        }
                    }
                }
                let header = c.header();
                let id = header.request_id.clone();
                c.lcm
                    .publish_on(channels::KB_DEMO, &kb_demo_t { header, demo_json })?;
                ids.push(c.wait(&id)?["keys"][0].clone());
            }
            json!({"stored": ids})
        }
        Cmd::LearnEntry {
            object_type,
            mode,
            seed,
        } => {
            let header = c.header();
            let id = header.request_id.clone();
            c.lcm.publish_on(
                channels::KB_LEARN_ENTRY,
                &kb_learn_entry_t {
                    header,
                    object_type,
                    mode,
                    seed,
                },
            )?;
            c.wait(&id)?
        }
        Cmd::Query { kind: k, filter } => {
            let header = c.header();
            let id = header.request_id.clone();
            let q = kb_query_t {
                header,
                kind: kind(&k)?,
                filter: filter.unwrap_or_default(),
            };
            c.lcm.publish_on(channels::KB_QUERY, &q)?;
            c.wait(&id)?
        }
        Cmd::LearnTask { demo_id, name } => {
            let header = c.header();
            let id = header.request_id.clone();
            let r = kb_learn_task_t {
                header,
                demo_id,
                task_name: name.unwrap_or_default(),
            };
            c.lcm.publish_on(channels::KB_TASK_LEARN, &r)?;
            c.wait(&id)?
        }
        Cmd::FetchTask { name } => {
            let header = c.header();
            let id = header.request_id.clone();
            c.lcm.publish_on(
                channels::KB_TASK_FETCH,
                &kb_fetch_task_t {
                    header,
                    task_name: name,
                },
            )?;
            c.wait(&id)?
        }
        Cmd::Delete { kind: k, key } => {
            let header = c.header();
            let id = header.request_id.clone();
            c.lcm.publish_on(
                channels::KB_DELETE,
                &kb_delete_t {
                    header,
                    kind: kind(&k)?,
                    key,
                },
            )?;
            c.wait(&id)?
        }
    };
    println!("{}", serde_json::to_string_pretty(&out)?);
    Ok(())
}
