//! Who may talk to the console. On a loopback address anyone on this machine may (as with the
//! command line); any other address must be asked for with `--allow-remote`, and then every
//! request must carry the token printed at start-up (`?token=` or `Authorization: Bearer`).
use std::net::SocketAddr;

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum AccessError {
    #[error("--console-addr {0}: not an address:port ({1})")]
    BadAddress(String, String),
    #[error(
        "--console-addr {0} is not a loopback address: the console can approve and run motions, so listening beyond this machine needs --allow-remote (a token is then printed and required)"
    )]
    RemoteNotAllowed(SocketAddr),
    #[error("cannot read a token from /dev/urandom: {0}")]
    Token(String),
}

/// Where to listen and the token requests need (None: none needed).
#[derive(Debug, Clone)]
pub struct Access {
    pub addr: SocketAddr,
    pub token: Option<String>,
}

impl Access {
    /// `addr` as given to `--console-addr`; `allow_remote` as `--allow-remote`.
    pub fn new(addr: &str, allow_remote: bool) -> Result<Access, AccessError> {
        let sa: SocketAddr = addr.parse().map_err(|e: std::net::AddrParseError| {
            AccessError::BadAddress(addr.into(), e.to_string())
        })?;
        if sa.ip().is_loopback() {
            return Ok(Access {
                addr: sa,
                token: None,
            });
        }
        if !allow_remote {
            return Err(AccessError::RemoteNotAllowed(sa));
        }
        Ok(Access {
            addr: sa,
            token: Some(new_token()?),
        })
    }

    /// The URL to open (with the token when one is needed). `bound` is the address actually
    /// bound (port 0 resolved).
    pub fn url(&self, bound: SocketAddr) -> String {
        let host = if bound.ip().is_unspecified() {
            "HOST".to_string()
        } else {
            bound.ip().to_string()
        };
        let host = if bound.is_ipv6() && host != "HOST" {
            format!("[{host}]")
        } else {
            host
        };
        match &self.token {
            Some(t) => format!("http://{host}:{}/?token={t}", bound.port()),
            None => format!("http://{host}:{}/", bound.port()),
        }
    }
}

/// 128 random bits as 32 lowercase hex digits.
pub fn new_token() -> Result<String, AccessError> {
    use std::io::Read;
    let mut b = [0u8; 16];
    std::fs::File::open("/dev/urandom")
        .and_then(|mut f| f.read_exact(&mut b))
        .map_err(|e| AccessError::Token(e.to_string()))?;
    Ok(b.iter().map(|x| format!("{x:02x}")).collect())
}

/// Compares in time independent of where the strings differ.
pub fn token_matches(expected: &str, given: &str) -> bool {
    let (a, b) = (expected.as_bytes(), given.as_bytes());
    if a.len() != b.len() {
        return false;
    }
    a.iter().zip(b).fold(0u8, |acc, (x, y)| acc | (x ^ y)) == 0
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn loopback_needs_no_token_other_addresses_need_the_flag_and_get_one() {
        let a = Access::new("127.0.0.1:8642", false).unwrap();
        assert_eq!(a.token, None);
        assert_eq!(a.url(a.addr), "http://127.0.0.1:8642/");
        let e = Access::new("0.0.0.0:8642", false).unwrap_err();
        assert_eq!(
            e,
            AccessError::RemoteNotAllowed("0.0.0.0:8642".parse().unwrap())
        );
        assert!(e.to_string().contains("--allow-remote"));
        let r = Access::new("192.168.1.5:9000", true).unwrap();
        let t = r.token.clone().unwrap();
        assert_eq!(t.len(), 32);
        assert!(t.chars().all(|c| c.is_ascii_hexdigit()));
        assert_eq!(r.url(r.addr), format!("http://192.168.1.5:9000/?token={t}"));
        // two tokens differ
        assert_ne!(t, Access::new("10.0.0.1:1", true).unwrap().token.unwrap());
        assert!(matches!(
            Access::new("localhost", false),
            Err(AccessError::BadAddress(..))
        ));
    }

    #[test]
    fn token_comparison() {
        assert!(token_matches("abcd", "abcd"));
        assert!(!token_matches("abcd", "abce"));
        assert!(!token_matches("abcd", "abc"));
        assert!(!token_matches("abcd", ""));
    }
}
