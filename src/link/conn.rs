//! Connection strings in the MAVLink ecosystem's form (`udpin:`, `udpout:`, `tcpout:`,
//! `tcpin:`, `serial:PATH:BAUD`), parsed with errors that say what is wrong.

use std::net::{SocketAddr, ToSocketAddrs};
use std::path::PathBuf;
use std::str::FromStr;

use super::error::LinkError;

/// A parsed connection string.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub enum Connection {
    /// Listen on a UDP port; any number of vehicles may send to it, each is answered at its own
    /// source address.
    UdpIn(SocketAddr),
    /// Send to a UDP address (the companion speaks first: its heartbeat opens the path).
    UdpOut(SocketAddr),
    /// Connect to a TCP server, reconnecting with backoff.
    TcpOut(SocketAddr),
    /// Accept TCP clients; each client is answered on its own connection.
    TcpIn(SocketAddr),
    /// A serial device at a baud rate.
    Serial { path: PathBuf, baud: u32 },
}

fn err(conn: &str, reason: impl Into<String>) -> LinkError {
    LinkError::Connection {
        conn: conn.to_string(),
        reason: reason.into(),
    }
}

fn socket_addr(conn: &str, rest: &str) -> Result<SocketAddr, LinkError> {
    let (host, port) = rest
        .rsplit_once(':')
        .ok_or_else(|| err(conn, "expected HOST:PORT after the scheme"))?;
    let host = host.trim_start_matches('[').trim_end_matches(']');
    if host.is_empty() {
        return Err(err(conn, "empty host"));
    }
    let port: u16 = port
        .parse()
        .map_err(|_| err(conn, format!("port `{port}` is not a number in 0..=65535")))?;
    (host, port)
        .to_socket_addrs()
        .map_err(|e| err(conn, format!("cannot resolve host `{host}`: {e}")))?
        .next()
        .ok_or_else(|| err(conn, format!("host `{host}` resolves to no address")))
}

impl FromStr for Connection {
    type Err = LinkError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let s = s.trim();
        let (scheme, rest) = s
            .split_once(':')
            .ok_or_else(|| err(s, "expected SCHEME:..., e.g. udpin:0.0.0.0:14550"))?;
        match scheme.to_ascii_lowercase().as_str() {
            "udpin" => Ok(Connection::UdpIn(socket_addr(s, rest)?)),
            "udpout" => Ok(Connection::UdpOut(socket_addr(s, rest)?)),
            "tcpout" | "tcp" => Ok(Connection::TcpOut(socket_addr(s, rest)?)),
            "tcpin" => Ok(Connection::TcpIn(socket_addr(s, rest)?)),
            "serial" => {
                let (path, baud) = rest
                    .rsplit_once(':')
                    .ok_or_else(|| err(s, "expected serial:PATH:BAUD"))?;
                if path.is_empty() {
                    return Err(err(s, "empty serial device path"));
                }
                let baud: u32 = baud
                    .parse()
                    .map_err(|_| err(s, format!("baud `{baud}` is not a number")))?;
                if super::serial::baud_constant(baud).is_none() {
                    return Err(err(s, format!("unsupported baud rate {baud}")));
                }
                Ok(Connection::Serial {
                    path: PathBuf::from(path),
                    baud,
                })
            }
            other => Err(err(
                s,
                format!("unknown scheme `{other}` (use udpin, udpout, tcpout, tcpin or serial)"),
            )),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_the_ecosystem_forms() {
        let a: SocketAddr = "127.0.0.1:14550".parse().expect("addr");
        assert_eq!(
            "udpin:127.0.0.1:14550".parse::<Connection>().ok(),
            Some(Connection::UdpIn(a))
        );
        assert_eq!(
            "udpout:127.0.0.1:14550".parse::<Connection>().ok(),
            Some(Connection::UdpOut(a))
        );
        assert_eq!(
            "tcpout:127.0.0.1:14550".parse::<Connection>().ok(),
            Some(Connection::TcpOut(a))
        );
        assert_eq!(
            "tcp:127.0.0.1:14550".parse::<Connection>().ok(),
            Some(Connection::TcpOut(a))
        );
        assert_eq!(
            "tcpin:127.0.0.1:14550".parse::<Connection>().ok(),
            Some(Connection::TcpIn(a))
        );
        assert!(matches!(
            "udpin:localhost:5".parse::<Connection>(),
            Ok(Connection::UdpIn(x)) if x.port() == 5
        ));
        assert!(
            matches!("udpin:[::1]:5".parse::<Connection>(), Ok(Connection::UdpIn(x)) if x.is_ipv6())
        );
        assert_eq!(
            "serial:/dev/ttyUSB0:57600".parse::<Connection>().ok(),
            Some(Connection::Serial {
                path: "/dev/ttyUSB0".into(),
                baud: 57600
            })
        );
    }

    #[test]
    fn errors_say_what_is_wrong() {
        let e = |s: &str| s.parse::<Connection>().expect_err(s).to_string();
        assert!(e("udpin:127.0.0.1").contains("HOST:PORT"));
        assert!(e("udpin:127.0.0.1:99999").contains("99999"));
        assert!(e("bogus:1:2").contains("unknown scheme `bogus`"));
        assert!(e("serial:/dev/x:123").contains("unsupported baud rate 123"));
        assert!(e("serial:/dev/x:fast").contains("fast"));
        assert!(e("nocolon").contains("SCHEME"));
    }
}
