//! Transports: one task per link owning its socket, serial port or TCP stream. Inbound bytes go
//! through the [`Decoder`] to the link core; outbound messages are encoded here (one sequence
//! number per link) and routed: a UDP listener remembers the source address of every system id
//! it hears and sends each vehicle's frames to its own peer (broadcasts go to every peer), TCP
//! clients reconnect with backoff, a TCP server answers each client on its own connection; every
//! frame sent or accepted goes to the tlog, every frame refused to its rejects file.

use std::collections::HashMap;
use std::net::{IpAddr, Ipv4Addr, Ipv6Addr, SocketAddr};
use std::sync::Arc;
use std::time::Duration;

use mavlink::dialects::common::MavMessage;
use tokio::io::{AsyncRead, AsyncReadExt, AsyncWrite, AsyncWriteExt};
use tokio::net::{TcpListener, TcpStream, UdpSocket};
use tokio::sync::mpsc::{self, UnboundedReceiver, UnboundedSender};
use tokio::task::JoinHandle;

use super::conn::Connection;
use super::error::LinkError;
use super::framing::{Decoded, Decoder, Encoder, Signing};
use super::serial::SerialPort;
use super::tlog::Tlog;

/// A message to send on a link: to one system id's peer, or to every peer (`None`).
#[derive(Debug, Clone)]
pub struct Outgoing {
    pub target: Option<u8>,
    pub msg: MavMessage,
}

/// Where a link delivers what it decodes.
pub trait Inbound: Send + Sync + 'static {
    /// Handle one decoded frame or discard; true if it was a frame and it was accepted.
    fn on_decoded(&self, link: usize, name: &str, d: &Decoded) -> bool;
}

/// Everything a link task needs besides its transport.
pub struct LinkCtx {
    pub index: usize,
    pub name: String,
    pub encoder: Encoder,
    pub inbound: Arc<dyn Inbound>,
    pub tlog: Option<Arc<Tlog>>,
    /// The link's signing state, if a key is configured (also given to the encoder).
    pub signing: Option<Arc<Signing>>,
}

impl LinkCtx {
    /// Check a received frame's signature, hand it (or the discard) to the link core, and record
    /// it: in the tlog if the core accepted it, in the rejects file if signing or the core
    /// refused it. Returns the system id of an authenticated frame (to learn its peer from).
    fn receive(&self, d: Decoded) -> Option<u8> {
        let (d, raw) = match d {
            Decoded::Frame(f) => match self.signing.as_ref().map(|s| s.verify(&f)) {
                Some(Err(why)) => (Decoded::Discard(Signing::reject(&f, why)), Some(f.raw)),
                _ => (Decoded::Frame(f), None),
            },
            other => (other, None),
        };
        let accepted = self.inbound.on_decoded(self.index, &self.name, &d);
        let (authenticated, raw) = match (&d, raw) {
            (Decoded::Frame(f), _) => (Some(f.sys_id), Some(&f.raw[..])),
            (Decoded::Discard(_), Some(ref r)) => {
                if let Some(t) = &self.tlog {
                    t.record_reject(r);
                }
                return None;
            }
            (Decoded::Discard(_), None) => (None, None),
        };
        if let (Some(t), Some(raw)) = (&self.tlog, raw) {
            if accepted {
                t.record(raw);
            } else {
                t.record_reject(raw);
            }
        }
        authenticated
    }

    fn sent(&self, bytes: &[u8]) {
        if let Some(t) = &self.tlog {
            t.record(bytes);
        }
    }
}

fn io_err(what: String) -> impl FnOnce(std::io::Error) -> LinkError {
    move |source| LinkError::Io { what, source }
}

/// Open the transport and spawn its task.
pub async fn spawn(
    conn: Connection,
    ctx: LinkCtx,
    rx: UnboundedReceiver<Outgoing>,
) -> Result<(JoinHandle<()>, Option<SocketAddr>), LinkError> {
    let name = ctx.name.clone();
    match conn {
        Connection::UdpIn(addr) => {
            let sock = UdpSocket::bind(addr)
                .await
                .map_err(io_err(format!("{name}: cannot bind {addr}")))?;
            let local = sock.local_addr().ok();
            Ok((tokio::spawn(run_udp(sock, None, rx, ctx)), local))
        }
        Connection::UdpOut(addr) => {
            let bind: IpAddr = match (addr.ip().is_loopback(), addr.is_ipv4()) {
                (true, true) => Ipv4Addr::LOCALHOST.into(),
                (true, false) => Ipv6Addr::LOCALHOST.into(),
                (false, true) => Ipv4Addr::UNSPECIFIED.into(),
                (false, false) => Ipv6Addr::UNSPECIFIED.into(),
            };
            let sock = UdpSocket::bind(SocketAddr::new(bind, 0))
                .await
                .map_err(io_err(format!("{name}: cannot bind a UDP socket")))?;
            let local = sock.local_addr().ok();
            Ok((tokio::spawn(run_udp(sock, Some(addr), rx, ctx)), local))
        }
        Connection::TcpOut(addr) => Ok((tokio::spawn(run_tcpout(addr, rx, ctx)), None)),
        Connection::TcpIn(addr) => {
            let l = TcpListener::bind(addr)
                .await
                .map_err(io_err(format!("{name}: cannot listen on {addr}")))?;
            let local = l.local_addr().ok();
            Ok((tokio::spawn(run_tcpin(l, rx, ctx)), local))
        }
        Connection::Serial { path, baud } => {
            let port = SerialPort::open(&path, baud)
                .map_err(io_err(format!("{name}: cannot open {}", path.display())))?;
            Ok((tokio::spawn(run_serial(port, rx, ctx)), None))
        }
    }
}

async fn run_udp(
    sock: UdpSocket,
    fixed: Option<SocketAddr>,
    mut rx: UnboundedReceiver<Outgoing>,
    mut ctx: LinkCtx,
) {
    let mut peers: HashMap<u8, SocketAddr> = HashMap::new();
    let mut buf = vec![0u8; 65_536];
    loop {
        tokio::select! {
            r = sock.recv_from(&mut buf) => match r {
                Ok((n, from)) => {
                    for d in Decoder::datagram(&buf[..n]) {
                        // Only checked (authenticated) frames teach where a system id lives.
                        if let (Some(sys_id), None) = (ctx.receive(d), fixed) {
                            if peers.insert(sys_id, from) != Some(from) {
                                tracing::debug!(link = %ctx.name, sys_id, peer = %from, "peer learned");
                            }
                        }
                    }
                }
                Err(e) => {
                    tracing::debug!(link = %ctx.name, error = %e, "UDP receive error");
                    tokio::time::sleep(Duration::from_millis(10)).await;
                }
            },
            out = rx.recv() => {
                let Some(out) = out else { break };
                let dests: Vec<SocketAddr> = match (fixed, out.target) {
                    (Some(a), _) => vec![a],
                    (None, Some(t)) => peers.get(&t).copied().into_iter().collect(),
                    (None, None) => {
                        let mut v: Vec<SocketAddr> = peers.values().copied().collect();
                        v.sort();
                        v.dedup();
                        v
                    }
                };
                if dests.is_empty() {
                    tracing::trace!(link = %ctx.name, target = ?out.target, "no peer yet; not sent");
                    continue;
                }
                let bytes = ctx.encoder.encode(&out.msg);
                let mut any = false;
                for d in dests {
                    match sock.send_to(&bytes, d).await {
                        Ok(_) => any = true,
                        Err(e) => tracing::debug!(link = %ctx.name, peer = %d, error = %e, "UDP send failed"),
                    }
                }
                if any {
                    ctx.sent(&bytes);
                }
            }
        }
    }
}

enum StreamEnd {
    Closed,
    Dropped(String),
}

async fn run_stream<S: AsyncRead + AsyncWrite>(
    s: S,
    rx: &mut UnboundedReceiver<Outgoing>,
    ctx: &mut LinkCtx,
) -> StreamEnd {
    let (mut r, mut w) = tokio::io::split(s);
    let mut dec = Decoder::new();
    let mut buf = vec![0u8; 4096];
    loop {
        tokio::select! {
            n = r.read(&mut buf) => match n {
                Ok(0) => return StreamEnd::Dropped("end of stream".into()),
                Ok(n) => {
                    for d in dec.push(&buf[..n], false) {
                        ctx.receive(d);
                    }
                }
                Err(e) => return StreamEnd::Dropped(e.to_string()),
            },
            out = rx.recv() => {
                let Some(out) = out else { return StreamEnd::Closed };
                let bytes = ctx.encoder.encode(&out.msg);
                if let Err(e) = w.write_all(&bytes).await {
                    return StreamEnd::Dropped(e.to_string());
                }
                ctx.sent(&bytes);
            }
        }
    }
}

/// Wait `d`, dropping outgoing messages meanwhile; false if the links were closed.
async fn idle(d: Duration, rx: &mut UnboundedReceiver<Outgoing>) -> bool {
    let sleep = tokio::time::sleep(d);
    tokio::pin!(sleep);
    loop {
        tokio::select! {
            _ = &mut sleep => return true,
            m = rx.recv() => if m.is_none() { return false },
        }
    }
}

async fn run_tcpout(addr: SocketAddr, mut rx: UnboundedReceiver<Outgoing>, mut ctx: LinkCtx) {
    let min = Duration::from_millis(100);
    let mut backoff = min;
    let mut failures = 0u32;
    loop {
        match TcpStream::connect(addr).await {
            Ok(s) => {
                let _ = s.set_nodelay(true);
                tracing::info!(link = %ctx.name, "TCP connected");
                backoff = min;
                failures = 0;
                match run_stream(s, &mut rx, &mut ctx).await {
                    StreamEnd::Closed => return,
                    StreamEnd::Dropped(why) => {
                        tracing::warn!(link = %ctx.name, reason = %why, "TCP connection dropped; reconnecting")
                    }
                }
            }
            Err(e) => {
                failures += 1;
                if failures == 1 || failures.is_power_of_two() {
                    tracing::warn!(link = %ctx.name, error = %e, attempts = failures, "TCP connect failed; retrying");
                }
            }
        }
        if !idle(backoff, &mut rx).await {
            return;
        }
        backoff = (backoff * 2).min(Duration::from_secs(5));
    }
}

async fn run_serial(port: SerialPort, mut rx: UnboundedReceiver<Outgoing>, mut ctx: LinkCtx) {
    match run_stream(port, &mut rx, &mut ctx).await {
        StreamEnd::Closed => {}
        StreamEnd::Dropped(why) => {
            tracing::warn!(link = %ctx.name, reason = %why, "serial port failed; link down")
        }
    }
}

enum ClientEvent {
    Decoded(u64, Decoded),
    Gone(u64),
}

async fn run_tcp_client(
    id: u64,
    s: TcpStream,
    mut out: UnboundedReceiver<Vec<u8>>,
    events: UnboundedSender<ClientEvent>,
) {
    let (mut r, mut w) = s.into_split();
    let mut dec = Decoder::new();
    let mut buf = vec![0u8; 4096];
    loop {
        tokio::select! {
            n = r.read(&mut buf) => match n {
                Ok(0) | Err(_) => break,
                Ok(n) => {
                    for d in dec.push(&buf[..n], false) {
                        let _ = events.send(ClientEvent::Decoded(id, d));
                    }
                }
            },
            b = out.recv() => {
                let Some(b) = b else { return };
                if w.write_all(&b).await.is_err() {
                    break;
                }
            }
        }
    }
    let _ = events.send(ClientEvent::Gone(id));
}

async fn run_tcpin(l: TcpListener, mut rx: UnboundedReceiver<Outgoing>, mut ctx: LinkCtx) {
    let (ev_tx, mut ev_rx) = mpsc::unbounded_channel();
    let mut clients: HashMap<u64, UnboundedSender<Vec<u8>>> = HashMap::new();
    let mut peers: HashMap<u8, u64> = HashMap::new();
    let mut next_id = 0u64;
    loop {
        tokio::select! {
            a = l.accept() => match a {
                Ok((s, from)) => {
                    let _ = s.set_nodelay(true);
                    let (tx, crx) = mpsc::unbounded_channel();
                    clients.insert(next_id, tx);
                    tokio::spawn(run_tcp_client(next_id, s, crx, ev_tx.clone()));
                    tracing::info!(link = %ctx.name, peer = %from, "TCP client connected");
                    next_id += 1;
                }
                Err(e) => {
                    tracing::warn!(link = %ctx.name, error = %e, "TCP accept failed");
                    tokio::time::sleep(Duration::from_millis(50)).await;
                }
            },
            ev = ev_rx.recv() => match ev {
                Some(ClientEvent::Decoded(id, d)) => {
                    if let Some(sys_id) = ctx.receive(d) {
                        peers.insert(sys_id, id);
                    }
                }
                Some(ClientEvent::Gone(id)) => {
                    clients.remove(&id);
                    peers.retain(|_, c| *c != id);
                    tracing::info!(link = %ctx.name, "TCP client disconnected");
                }
                None => {}
            },
            out = rx.recv() => {
                let Some(out) = out else { break };
                let dests: Vec<u64> = match out.target {
                    Some(t) => peers.get(&t).copied().into_iter().collect(),
                    None => clients.keys().copied().collect(),
                };
                if dests.is_empty() {
                    continue;
                }
                let bytes = ctx.encoder.encode(&out.msg);
                let mut any = false;
                for id in dests {
                    if let Some(tx) = clients.get(&id) {
                        any |= tx.send(bytes.clone()).is_ok();
                    }
                }
                if any {
                    ctx.sent(&bytes);
                }
            }
        }
    }
}
