//! LCM provider URLs: `udpm://GROUP:PORT?ttl=N&recv_buf_size=N`, `memq://[NAME]`,
//! `file://PATH?mode=r|w|a&speed=S`. `LCM_DEFAULT_URL` picks the URL when none is given.

use std::net::Ipv4Addr;
use std::path::PathBuf;

pub const DEFAULT_URL: &str = "udpm://239.255.76.67:7667?ttl=0";

#[derive(Debug, Clone, PartialEq)]
pub enum Url {
    Udpm {
        group: Ipv4Addr,
        port: u16,
        ttl: u32,
        recv_buf_size: Option<usize>,
    },
    /// In-process bus. Instances with the same non-empty name share one bus; the empty name is
    /// private to one handle (as in liblcm).
    Memq { name: String },
    File {
        path: PathBuf,
        mode: FileMode,
        speed: f64,
    },
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FileMode {
    Read,
    Write,
    Append,
}

#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("bad LCM URL '{url}': {reason}")]
pub struct UrlError {
    pub url: String,
    pub reason: String,
}

impl Url {
    /// The URL from `LCM_DEFAULT_URL`, or liblcm's default.
    pub fn from_env() -> Result<Url, UrlError> {
        match std::env::var("LCM_DEFAULT_URL") {
            Ok(u) if !u.is_empty() => Url::parse(&u),
            _ => Url::parse(DEFAULT_URL),
        }
    }

    pub fn parse(url: &str) -> Result<Url, UrlError> {
        let err = |reason: String| UrlError {
            url: url.to_string(),
            reason,
        };
        let (scheme, rest) = url
            .split_once("://")
            .ok_or_else(|| err("expected PROVIDER://...".into()))?;
        let (target, query) = rest.split_once('?').unwrap_or((rest, ""));
        let mut opts: Vec<(&str, &str)> = Vec::new();
        for kv in query.split('&').filter(|s| !s.is_empty()) {
            let (k, v) = kv
                .split_once('=')
                .ok_or_else(|| err(format!("option '{kv}' has no '='")))?;
            opts.push((k, v));
        }
        match scheme {
            "udpm" => {
                let (mut group, mut port) = (Ipv4Addr::new(239, 255, 76, 67), 7667u16);
                if !target.is_empty() {
                    let (g, p) = target.split_once(':').unwrap_or((target, "7667"));
                    group = g
                        .parse()
                        .map_err(|_| err(format!("'{g}' is not an IPv4 address")))?;
                    port = p.parse().map_err(|_| err(format!("'{p}' is not a port")))?;
                }
                if !group.is_multicast() {
                    return Err(err(format!("{group} is not a multicast address")));
                }
                let (mut ttl, mut recv_buf_size) = (0u32, None);
                for (k, v) in opts {
                    match k {
                        "ttl" => {
                            ttl = v
                                .parse()
                                .map_err(|_| err(format!("ttl '{v}' is not a number")))?
                        }
                        "recv_buf_size" => {
                            recv_buf_size =
                                Some(v.parse().map_err(|_| {
                                    err(format!("recv_buf_size '{v}' is not a number"))
                                })?)
                        }
                        _ => return Err(err(format!("unknown udpm option '{k}'"))),
                    }
                }
                if ttl > 255 {
                    return Err(err(format!("ttl {ttl} is over 255")));
                }
                Ok(Url::Udpm {
                    group,
                    port,
                    ttl,
                    recv_buf_size,
                })
            }
            "memq" => {
                if let Some((k, _)) = opts.first() {
                    return Err(err(format!("unknown memq option '{k}'")));
                }
                Ok(Url::Memq {
                    name: target.to_string(),
                })
            }
            "file" => {
                if target.is_empty() {
                    return Err(err("file:// needs a path".into()));
                }
                let (mut mode, mut speed) = (FileMode::Read, 1.0f64);
                for (k, v) in opts {
                    match k {
                        "mode" => {
                            mode = match v {
                                "r" => FileMode::Read,
                                "w" => FileMode::Write,
                                "a" => FileMode::Append,
                                _ => return Err(err(format!("mode '{v}' is not r, w or a"))),
                            }
                        }
                        "speed" => {
                            speed = v
                                .parse()
                                .map_err(|_| err(format!("speed '{v}' is not a number")))?;
                            if !(speed >= 0.0 && speed.is_finite()) {
                                return Err(err(format!(
                                    "speed {v} must be >= 0 (0: as fast as possible)"
                                )));
                            }
                        }
                        _ => return Err(err(format!("unknown file option '{k}'"))),
                    }
                }
                Ok(Url::File {
                    path: PathBuf::from(target),
                    mode,
                    speed,
                })
            }
            other => Err(err(format!(
                "unknown provider '{other}' (udpm, memq, file)"
            ))),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_like_liblcm() {
        assert_eq!(
            Url::parse(DEFAULT_URL).unwrap(),
            Url::Udpm {
                group: Ipv4Addr::new(239, 255, 76, 67),
                port: 7667,
                ttl: 0,
                recv_buf_size: None
            }
        );
        assert_eq!(
            Url::parse("udpm://239.1.2.3:9000?ttl=1&recv_buf_size=2097152").unwrap(),
            Url::Udpm {
                group: Ipv4Addr::new(239, 1, 2, 3),
                port: 9000,
                ttl: 1,
                recv_buf_size: Some(2097152)
            }
        );
        assert!(matches!(
            Url::parse("udpm://").unwrap(),
            Url::Udpm { port: 7667, .. }
        ));
        assert_eq!(
            Url::parse("file:///tmp/x.lcmlog?mode=w").unwrap(),
            Url::File {
                path: "/tmp/x.lcmlog".into(),
                mode: FileMode::Write,
                speed: 1.0
            }
        );
        assert_eq!(
            Url::parse("memq://bus").unwrap(),
            Url::Memq { name: "bus".into() }
        );
    }

    #[test]
    fn rejects_bad_urls_with_reasons() {
        for (u, why) in [
            ("udpm://10.0.0.1:7667", "not a multicast"),
            ("udpm://239.255.76.67:99999", "not a port"),
            ("udpm://239.255.76.67:7667?ttl=x", "ttl"),
            ("udpm://239.255.76.67:7667?bogus=1", "unknown udpm option"),
            ("file:///x?mode=q", "mode"),
            ("file:///x?speed=-1", "speed"),
            ("tcpq://x", "unknown provider"),
            ("nonsense", "PROVIDER://"),
        ] {
            let e = Url::parse(u).unwrap_err();
            assert!(e.reason.contains(why), "{u}: {}", e.reason);
        }
    }
}
