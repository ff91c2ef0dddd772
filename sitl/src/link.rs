//! Transport of one vehicle: a UDP socket (default) or a TCP server, both on tokio.
//!
//! UDP: the vehicle answers every peer address that has sent it a datagram (a ground station and
//! the companion can listen at once); each outgoing frame is one datagram and one datagram may
//! carry several incoming frames. TCP: every connected client gets the stream and its bytes are
//! parsed as one continuous stream (frames may span reads). Sends never block the vehicle: a UDP
//! send that would block and a TCP client whose queue is full lose that frame.
//!
//! Signing: with a key ([`Link::set_signing`]) the parsers verify every frame received and
//! [`Link::encode`] / [`Link::sign`] sign every frame sent (see [`crate::signing`]).

use std::collections::HashMap;
use std::net::SocketAddr;
use std::sync::Arc;

use mavlink::dialects::common::MavMessage;

use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::{TcpListener, TcpStream, UdpSocket};
use tokio::sync::{mpsc, watch};
use tokio::task::JoinHandle;

use crate::frame::{self, FrameParser, Parsed};
use crate::signing::VehicleSigning;

/// Most UDP peers remembered per vehicle (oldest forgotten first).
const MAX_UDP_PEERS: usize = 16;
/// Frames queued per TCP client before frames are dropped.
const TCP_CLIENT_QUEUE: usize = 1024;

/// Who sent something / whom to send to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Peer {
    Udp(SocketAddr),
    Tcp(u64),
}

/// Bytes received from one peer.
#[derive(Debug)]
pub struct Received {
    pub peer: Peer,
    pub bytes: Vec<u8>,
}

pub(crate) enum TcpEvent {
    Connected(u64, mpsc::Sender<Vec<u8>>),
    Data(u64, Vec<u8>),
    Closed(u64),
}

/// The socket side of a vehicle.
pub enum Link {
    Udp {
        socket: UdpSocket,
        peers: Vec<SocketAddr>,
        buf: Vec<u8>,
        signing: Option<Arc<VehicleSigning>>,
    },
    Tcp {
        events: mpsc::Receiver<TcpEvent>,
        clients: HashMap<u64, (mpsc::Sender<Vec<u8>>, FrameParser)>,
        acceptor: JoinHandle<()>,
        signing: Option<Arc<VehicleSigning>>,
    },
}

impl Link {
    pub async fn bind_udp(addr: SocketAddr) -> std::io::Result<(Link, SocketAddr)> {
        let socket = UdpSocket::bind(addr).await?;
        let local = socket.local_addr()?;
        Ok((
            Link::Udp {
                socket,
                peers: Vec::new(),
                buf: vec![0; 65_536],
                signing: None,
            },
            local,
        ))
    }

    pub async fn bind_tcp(
        addr: SocketAddr,
        shutdown: watch::Receiver<bool>,
    ) -> std::io::Result<(Link, SocketAddr)> {
        let listener = TcpListener::bind(addr).await?;
        let local = listener.local_addr()?;
        let (tx, events) = mpsc::channel(256);
        let acceptor = tokio::spawn(accept_loop(listener, tx, shutdown));
        Ok((
            Link::Tcp {
                events,
                clients: HashMap::new(),
                acceptor,
                signing: None,
            },
            local,
        ))
    }

    /// Waits for the next bytes from a peer (cancel safe). `None` = nothing to process.
    pub async fn recv(&mut self) -> Option<Received> {
        match self {
            Link::Udp { socket, buf, .. } => match socket.recv_from(buf).await {
                Ok((n, from)) => Some(Received {
                    peer: Peer::Udp(from),
                    bytes: buf[..n].to_vec(),
                }),
                Err(e) => {
                    // E.g. ICMP port unreachable from a departed peer: not fatal.
                    tracing::debug!(error = %e, "udp recv error");
                    None
                }
            },
            Link::Tcp {
                events,
                clients,
                signing,
                ..
            } => match events.recv().await {
                Some(TcpEvent::Connected(id, tx)) => {
                    clients.insert(id, (tx, FrameParser::with_signing(signing.clone())));
                    None
                }
                Some(TcpEvent::Data(id, bytes)) => Some(Received {
                    peer: Peer::Tcp(id),
                    bytes,
                }),
                Some(TcpEvent::Closed(id)) => {
                    clients.remove(&id);
                    None
                }
                None => {
                    // Acceptor gone (shutdown): park forever; the shutdown branch ends the task.
                    std::future::pending::<()>().await;
                    None
                }
            },
        }
    }

    /// Verify every frame received with this signing state and sign every frame sent (`None`:
    /// no signing). Set before the vehicle runs.
    pub fn set_signing(&mut self, s: Option<Arc<VehicleSigning>>) {
        match self {
            Link::Udp { signing, .. } | Link::Tcp { signing, .. } => *signing = s,
        }
    }

    fn signing(&self) -> Option<&VehicleSigning> {
        match self {
            Link::Udp { signing, .. } | Link::Tcp { signing, .. } => signing.as_deref(),
        }
    }

    /// Whether frames are signed and verified.
    pub fn signs(&self) -> bool {
        self.signing().is_some()
    }

    /// One MAVLink 2 frame from (`sys_id`, component 1), signed if the link has a key.
    pub fn encode(&self, sys_id: u8, seq: u8, msg: &MavMessage) -> Vec<u8> {
        self.sign(frame::encode(sys_id, seq, msg))
    }

    /// An encoded unsigned MAVLink 2 frame, signed if the link has a key.
    pub fn sign(&self, bytes: Vec<u8>) -> Vec<u8> {
        match self.signing() {
            Some(s) => s.sign(&bytes),
            None => bytes,
        }
    }

    /// Splits received bytes into frames (a UDP datagram is complete on its own).
    pub fn parse(&mut self, rx: &Received, out: &mut Vec<Parsed>) {
        match (self, rx.peer) {
            (Link::Udp { signing, .. }, _) => {
                let mut p = FrameParser::with_signing(signing.clone());
                p.push(&rx.bytes, out);
                p.finish(out);
            }
            (Link::Tcp { clients, .. }, Peer::Tcp(id)) => {
                if let Some((_, p)) = clients.get_mut(&id) {
                    p.push(&rx.bytes, out);
                }
            }
            (Link::Tcp { .. }, Peer::Udp(_)) => {}
        }
    }

    /// Remembers a UDP peer as a telemetry destination (TCP clients are known from connect).
    pub fn learn(&mut self, peer: Peer) {
        if let (Link::Udp { peers, .. }, Peer::Udp(addr)) = (self, peer) {
            if !peers.contains(&addr) {
                if peers.len() >= MAX_UDP_PEERS {
                    peers.remove(0);
                }
                peers.push(addr);
            }
        }
    }

    /// Everybody the telemetry goes to.
    pub fn peers(&self) -> Vec<Peer> {
        match self {
            Link::Udp { peers, .. } => peers.iter().map(|a| Peer::Udp(*a)).collect(),
            Link::Tcp { clients, .. } => clients.keys().map(|id| Peer::Tcp(*id)).collect(),
        }
    }

    /// Sends one frame to one peer without blocking; returns whether it went out.
    pub fn send(&mut self, peer: Peer, frame: &[u8]) -> bool {
        match (self, peer) {
            (Link::Udp { socket, .. }, Peer::Udp(addr)) => socket.try_send_to(frame, addr).is_ok(),
            (Link::Tcp { clients, .. }, Peer::Tcp(id)) => match clients.get(&id) {
                Some((tx, _)) => match tx.try_send(frame.to_vec()) {
                    Ok(()) => true,
                    Err(mpsc::error::TrySendError::Full(_)) => false,
                    Err(mpsc::error::TrySendError::Closed(_)) => {
                        clients.remove(&id);
                        false
                    }
                },
                None => false,
            },
            _ => false,
        }
    }
}

impl Drop for Link {
    fn drop(&mut self) {
        if let Link::Tcp { acceptor, .. } = self {
            acceptor.abort();
        }
    }
}

async fn accept_loop(
    listener: TcpListener,
    events: mpsc::Sender<TcpEvent>,
    mut shutdown: watch::Receiver<bool>,
) {
    let mut next_id = 0u64;
    loop {
        tokio::select! {
            _ = shutdown.changed() => return,
            r = listener.accept() => match r {
                Ok((stream, from)) => {
                    let _ = stream.set_nodelay(true);
                    tracing::debug!(%from, "tcp client connected");
                    next_id += 1;
                    let (tx, rx) = mpsc::channel(TCP_CLIENT_QUEUE);
                    if events.send(TcpEvent::Connected(next_id, tx)).await.is_err() {
                        return;
                    }
                    tokio::spawn(client(next_id, stream, rx, events.clone(), shutdown.clone()));
                }
                Err(e) => tracing::debug!(error = %e, "tcp accept failed"),
            }
        }
    }
}

async fn client(
    id: u64,
    stream: TcpStream,
    mut outgoing: mpsc::Receiver<Vec<u8>>,
    events: mpsc::Sender<TcpEvent>,
    mut shutdown: watch::Receiver<bool>,
) {
    let (mut rd, mut wr) = stream.into_split();
    let writer = async move {
        while let Some(frame) = outgoing.recv().await {
            if wr.write_all(&frame).await.is_err() {
                break;
            }
        }
    };
    let reader = async {
        let mut buf = vec![0u8; 4096];
        loop {
            match rd.read(&mut buf).await {
                Ok(0) | Err(_) => break,
                Ok(n) => {
                    if events
                        .send(TcpEvent::Data(id, buf[..n].to_vec()))
                        .await
                        .is_err()
                    {
                        break;
                    }
                }
            }
        }
    };
    tokio::select! {
        _ = shutdown.changed() => {}
        _ = writer => {}
        _ = reader => {}
    }
    let _ = events.send(TcpEvent::Closed(id)).await;
}
