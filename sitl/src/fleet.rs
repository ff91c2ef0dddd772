//! Spawning a fleet and the [`Fleet`] handle tests and the binary hold: bound endpoints, ground
//! truth, counters, fault injection and shutdown. Each vehicle runs as its own tokio task on the
//! caller's runtime.

use std::net::SocketAddr;
use std::sync::{Arc, Mutex};

use tokio::sync::watch;
use tokio::task::JoinHandle;

use crate::clock::SimClock;
use crate::config::{Endpoint, FleetConfig};
use crate::error::SitlError;
use crate::faults::{Faults, LossWindow, Scheduled};
use crate::link::Link;
use crate::observe::{TrueState, VehicleStats};
use crate::sim::VehicleSim;
use crate::vehicle::{lock, Shared, VehicleTask};

/// Transport a vehicle listens on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Transport {
    Udp,
    Tcp,
}

impl std::fmt::Display for Transport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Transport::Udp => "udp",
            Transport::Tcp => "tcp",
        })
    }
}

struct VehicleHandle {
    sys_id: u8,
    addr: SocketAddr,
    transport: Transport,
    shared: Arc<Mutex<Shared>>,
    task: JoinHandle<()>,
}

/// A running fleet. Dropping it stops the vehicles too; `shutdown` also waits for them.
pub struct Fleet {
    clock: SimClock,
    vehicles: Vec<VehicleHandle>,
    shutdown: watch::Sender<bool>,
}

/// Validates `cfg`, binds every vehicle's socket, starts the tasks and returns once all listen.
/// Nothing is started if any socket fails to bind.
pub async fn spawn(cfg: FleetConfig) -> Result<Fleet, SitlError> {
    cfg.validate()?;
    let (shutdown, shutdown_rx) = watch::channel(false);
    let mut bound = Vec::with_capacity(cfg.vehicles.len());
    for v in &cfg.vehicles {
        let bind_err = |source| SitlError::Bind {
            sys_id: v.sys_id,
            endpoint: v.endpoint.clone(),
            source,
        };
        let (link, addr, transport) = match Endpoint::parse(&v.endpoint) {
            Some(Endpoint::Udp(a)) => {
                let (l, addr) = Link::bind_udp(a).await.map_err(bind_err)?;
                (l, addr, Transport::Udp)
            }
            Some(Endpoint::Tcp(a)) => {
                let (l, addr) = Link::bind_tcp(a, shutdown_rx.clone())
                    .await
                    .map_err(bind_err)?;
                (l, addr, Transport::Tcp)
            }
            None => {
                return Err(SitlError::Config(crate::error::ConfigError::Invalid {
                    field: "vehicle.endpoint".into(),
                    value: v.endpoint.clone(),
                    reason: "expected udp:IP:PORT or tcp:IP:PORT".into(),
                }))
            }
        };
        bound.push((v, link, addr, transport));
    }
    let signing = match &cfg.signing {
        Some(s) => Some((s.load_key()?, s.link_id)),
        None => None,
    };
    let clock = SimClock::start(cfg.speedup);
    let mut vehicles = Vec::with_capacity(bound.len());
    for (v, mut link, addr, transport) in bound {
        // One signing state per vehicle: replay protection is per stream and per link.
        link.set_signing(
            signing
                .as_ref()
                .map(|(k, id)| Arc::new(crate::signing::VehicleSigning::new(k, *id))),
        );
        let sim = VehicleSim::new(&cfg, v);
        let faults = Faults::from(&v.faults);
        let shared = Arc::new(Mutex::new(Shared {
            true_state: sim.true_state(),
            stats: VehicleStats::default(),
            faults,
        }));
        let mut task = VehicleTask::new(
            sim,
            link,
            clock,
            shared.clone(),
            LossWindow::from_config(&v.faults),
            cfg.seed,
        );
        task.scheduled = Scheduled::from_config(&v.faults);
        let task = tokio::spawn(task.run(shutdown_rx.clone()));
        vehicles.push(VehicleHandle {
            sys_id: v.sys_id,
            addr,
            transport,
            shared,
            task,
        });
    }
    Ok(Fleet {
        clock,
        vehicles,
        shutdown,
    })
}

impl Fleet {
    fn get(&self, sys_id: u8) -> Option<&VehicleHandle> {
        self.vehicles.iter().find(|v| v.sys_id == sys_id)
    }

    /// (sys_id, bound address) per vehicle, in config order.
    pub fn endpoints(&self) -> Vec<(u8, SocketAddr)> {
        self.vehicles.iter().map(|v| (v.sys_id, v.addr)).collect()
    }

    /// (sys_id, transport, bound address) per vehicle, in config order.
    pub fn endpoints_with_transport(&self) -> Vec<(u8, Transport, SocketAddr)> {
        self.vehicles
            .iter()
            .map(|v| (v.sys_id, v.transport, v.addr))
            .collect()
    }

    /// Ground truth of a vehicle as of its last wake-up (see `TrueState::sim_time_s`).
    pub fn true_state(&self, sys_id: u8) -> Option<TrueState> {
        self.get(sys_id).map(|v| lock(&v.shared).true_state)
    }

    /// Ground truth of every vehicle, in config order.
    pub fn true_states(&self) -> Vec<(u8, TrueState)> {
        self.vehicles
            .iter()
            .map(|v| (v.sys_id, lock(&v.shared).true_state))
            .collect()
    }

    /// Simulated seconds since spawn (the fleet clock).
    pub fn sim_time_s(&self) -> f64 {
        self.clock.now_s()
    }

    /// Replaces a vehicle's run-time faults (the configured loss window stays in force).
    pub fn set_faults(&self, sys_id: u8, faults: Faults) -> Result<(), SitlError> {
        faults.validate(sys_id)?;
        let v = self.get(sys_id).ok_or(SitlError::UnknownVehicle(sys_id))?;
        lock(&v.shared).faults = faults;
        Ok(())
    }

    /// The faults currently set for a vehicle.
    pub fn faults(&self, sys_id: u8) -> Option<Faults> {
        self.get(sys_id).map(|v| lock(&v.shared).faults)
    }

    /// Counters of a vehicle as of its last wake-up.
    pub fn stats(&self, sys_id: u8) -> Option<VehicleStats> {
        self.get(sys_id).map(|v| lock(&v.shared).stats)
    }

    /// Stops every vehicle and waits for their tasks to end.
    pub async fn shutdown(mut self) {
        let _ = self.shutdown.send(true);
        for v in std::mem::take(&mut self.vehicles) {
            let _ = v.task.await;
        }
    }
}

impl Drop for Fleet {
    fn drop(&mut self) {
        let _ = self.shutdown.send(true);
    }
}
