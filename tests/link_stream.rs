//! Stream links: serial over a real pseudo-terminal pair (`openpty`), and a TCP client link
//! that reconnects after the server drops it. Frames are split across writes to prove that the
//! decoder reassembles them.

use std::io::{Read, Write};
use std::os::fd::{FromRawFd, OwnedFd};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use mavlink::dialects::common::{MavMessage, MavType, GLOBAL_POSITION_INT_DATA, HEARTBEAT_DATA};
use mavlink::MavHeader;
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::TcpListener;
use wingman::link::framing::{encode_v1, encode_v2, Decoded, Decoder, Frame};
use wingman::link::{LinkConfig, LinkEvent, Links, MissionClock, Origin, Profile, VehicleLink};
use wingman::vehicle::Setpoint;

fn config() -> LinkConfig {
    LinkConfig {
        origin: Some(Origin {
            lat_deg: 47.0,
            lon_deg: 8.0,
            alt_m: 0.0,
        }),
        telemetry_timeout_s: 20.0,
        command_ack_timeout_s: 0.1,
        command_attempts: 1,
        ..LinkConfig::default()
    }
}

fn vehicle(connection: String) -> VehicleLink {
    VehicleLink {
        sys_id: 1,
        component_id: 1,
        connection,
        profile: Profile::Generic,
        thrust_max_n: 6000.0,
        roll_max_rad: 1.0,
    }
}

fn hdr() -> MavHeader {
    MavHeader {
        system_id: 1,
        component_id: 1,
        sequence: 0,
    }
}

fn heartbeat() -> MavMessage {
    MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        mavtype: MavType::MAV_TYPE_FIXED_WING,
        ..Default::default()
    })
}

fn gpi(boot_ms: u32) -> MavMessage {
    MavMessage::GLOBAL_POSITION_INT(GLOBAL_POSITION_INT_DATA {
        time_boot_ms: boot_ms,
        lat: 470_000_000 + boot_ms as i32,
        lon: 80_000_000,
        vx: 1500,
        ..Default::default()
    })
}

fn telemetry_count(events: &[LinkEvent]) -> usize {
    events
        .iter()
        .filter(|e| matches!(e, LinkEvent::Telemetry(t) if t.sys_id == 1))
        .count()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn serial_link_over_a_pty_pair() {
    let (mut master, mut slave) = (0, 0);
    let mut name = [0 as libc::c_char; 128];
    // SAFETY: out-pointers are valid; termios and winsize may be null.
    let r = unsafe {
        libc::openpty(
            &mut master,
            &mut slave,
            name.as_mut_ptr(),
            std::ptr::null(),
            std::ptr::null(),
        )
    };
    assert_eq!(r, 0, "openpty: {}", std::io::Error::last_os_error());
    // SAFETY: openpty returned two fresh fds that we own.
    let _slave = unsafe { OwnedFd::from_raw_fd(slave) };
    let master = unsafe { std::fs::File::from_raw_fd(master) };
    // SAFETY: openpty wrote a NUL-terminated path into `name`.
    let path = unsafe { std::ffi::CStr::from_ptr(name.as_ptr()) }
        .to_str()
        .expect("utf8 pty path")
        .to_string();

    let clock = MissionClock::new(20.0).expect("clock");
    let conn = format!("serial:{path}:115200");
    let (links, mut rx) = Links::open(&config(), &[vehicle(conn)], clock, None)
        .await
        .expect("open serial");
    links
        .set_setpoint(1, Setpoint::new(3000.0, 0.2))
        .expect("sp");

    // The vehicle side: read everything from the master in a thread.
    let got: Arc<Mutex<Vec<Frame>>> = Arc::default();
    let mut reader = master.try_clone().expect("clone master");
    let got2 = Arc::clone(&got);
    std::thread::spawn(move || {
        let mut d = Decoder::new();
        let mut buf = [0u8; 512];
        while let Ok(n) = reader.read(&mut buf) {
            if n == 0 {
                break;
            }
            for x in d.push(&buf[..n], false) {
                if let Decoded::Frame(f) = x {
                    got2.lock().expect("lock").push(*f);
                }
            }
        }
    });
    let mut writer = master;
    let mut bytes = encode_v2(hdr(), &heartbeat());
    for i in 0..10 {
        bytes.extend(encode_v2(hdr(), &gpi(1000 + 100 * i)));
    }
    // MAVLink 1 is accepted in too.
    bytes.extend(encode_v1(hdr(), &gpi(2100)));
    let writes = tokio::task::spawn_blocking(move || {
        for chunk in bytes.chunks(13) {
            writer.write_all(chunk).expect("write pty");
            std::thread::sleep(Duration::from_millis(2));
        }
        writer
    });
    let _writer = writes.await.expect("writes");
    let mut events = Vec::new();
    let end = tokio::time::Instant::now() + Duration::from_millis(500);
    while let Ok(Some(e)) = tokio::time::timeout_at(end, rx.recv()).await {
        events.push(e);
    }
    assert_eq!(telemetry_count(&events), 11, "{events:?}");
    assert!(events.contains(&LinkEvent::Connected { sys_id: 1 }));
    let frames = got.lock().expect("lock").clone();
    assert!(frames
        .iter()
        .any(|f| matches!(&f.msg, MavMessage::HEARTBEAT(h) if h.mavtype == MavType::MAV_TYPE_ONBOARD_CONTROLLER && f.sys_id == 250)));
    assert!(frames
        .iter()
        .any(|f| matches!(&f.msg, MavMessage::SET_ATTITUDE_TARGET(s) if s.target_system == 1)));
    links.close().await.expect("close");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn tcpout_reconnects_after_the_server_drops_it() {
    let listener = TcpListener::bind("127.0.0.1:0").await.expect("bind");
    let addr = listener.local_addr().expect("addr");
    let clock = MissionClock::new(20.0).expect("clock");
    let (links, mut rx) = Links::open(&config(), &[vehicle(format!("tcpout:{addr}"))], clock, None)
        .await
        .expect("open tcp");
    let mut seen_heartbeats = 0;
    for round in 0..2u32 {
        let (mut s, _) = tokio::time::timeout(Duration::from_secs(5), listener.accept())
            .await
            .expect("companion (re)connects")
            .expect("accept");
        // Telemetry, split mid-frame across two writes (the second round's fix 0.3 s later on
        // the vehicle's clock: a fix dated after it arrived would be refused).
        let mut bytes = encode_v2(hdr(), &heartbeat());
        bytes.extend(encode_v2(hdr(), &gpi(1000 + 300 * round)));
        let cut = bytes.len() - 7;
        s.write_all(&bytes[..cut]).await.expect("write");
        tokio::time::sleep(Duration::from_millis(20)).await;
        s.write_all(&bytes[cut..]).await.expect("write");
        // Read until a companion heartbeat arrives.
        let mut d = Decoder::new();
        let mut buf = [0u8; 1024];
        let got_hb = tokio::time::timeout(Duration::from_secs(2), async {
            loop {
                let n = s.read(&mut buf).await.unwrap_or(0);
                if n == 0 {
                    return false;
                }
                for x in d.push(&buf[..n], false) {
                    if let Decoded::Frame(f) = x {
                        if matches!(f.msg, MavMessage::HEARTBEAT(_)) && f.sys_id == 250 {
                            return true;
                        }
                    }
                }
            }
        })
        .await
        .unwrap_or(false);
        assert!(got_hb, "round {round}: no heartbeat from the companion");
        seen_heartbeats += 1;
        drop(s);
    }
    assert_eq!(seen_heartbeats, 2);
    let mut events = Vec::new();
    while let Ok(Some(e)) = tokio::time::timeout(Duration::from_millis(100), rx.recv()).await {
        events.push(e);
    }
    assert_eq!(telemetry_count(&events), 2, "{events:?}");
    links.close().await.expect("close");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn tcpin_answers_each_vehicle_on_its_own_connection() {
    let clock = MissionClock::new(20.0).expect("clock");
    let conn = "tcpin:127.0.0.1:0";
    let mut v2 = vehicle(conn.into());
    v2.sys_id = 2;
    let (links, mut rx) = Links::open(&config(), &[vehicle(conn.into()), v2], clock, None)
        .await
        .expect("open tcpin");
    let addr = links.local_addr(conn).expect("listening address");
    let mut streams = Vec::new();
    for sys in [1u8, 2] {
        let mut s = tokio::net::TcpStream::connect(addr).await.expect("connect");
        let h = MavHeader {
            system_id: u32::from(sys),
            ..hdr()
        };
        let mut bytes = encode_v2(h, &heartbeat());
        bytes.extend(encode_v2(h, &gpi(1000)));
        s.write_all(&bytes).await.expect("write");
        streams.push((sys, s));
    }
    // Wait until both are fresh, then command them.
    let mut fresh = 0;
    while fresh < 2 {
        match tokio::time::timeout(Duration::from_secs(2), rx.recv()).await {
            Ok(Some(LinkEvent::Telemetry(_))) => fresh += 1,
            Ok(Some(_)) => {}
            other => panic!("no telemetry: {other:?}"),
        }
    }
    links
        .set_setpoint(1, Setpoint::new(1000.0, 0.1))
        .expect("sp1");
    links
        .set_setpoint(2, Setpoint::new(1000.0, -0.1))
        .expect("sp2");
    for (sys, s) in streams.iter_mut() {
        let mut d = Decoder::new();
        let mut buf = [0u8; 2048];
        let mut targets = Vec::new();
        let _ = tokio::time::timeout(Duration::from_millis(300), async {
            while let Ok(n) = s.read(&mut buf).await {
                if n == 0 {
                    break;
                }
                for x in d.push(&buf[..n], false) {
                    if let Decoded::Frame(f) = x {
                        if let MavMessage::SET_ATTITUDE_TARGET(t) = &f.msg {
                            targets.push(t.target_system);
                        }
                    }
                }
            }
        })
        .await;
        assert!(targets.len() >= 3, "vehicle {sys}: {targets:?}");
        assert!(
            targets.iter().all(|t| t == sys),
            "vehicle {sys} got {targets:?}"
        );
    }
    links.close().await.expect("close");
}
