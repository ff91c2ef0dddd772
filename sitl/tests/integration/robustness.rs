//! Malformed input: garbage bytes, bad CRC, truncated frames and unknown message ids neither stop
//! the stream nor crash the fleet, over UDP (several frames per datagram) and TCP (frames split
//! across writes). TCP clients each get the stream.

use std::time::Duration;

use mavlink::dialects::common::{MavCmd, MavMessage, MavResult};
use std::io::Write;
use wingman_sitl::FleetConfig;

use crate::common::{addr_of, command_long, config, encode, start, Client};

/// A CRC-valid MAVLink 2 frame with message id 0xABCDE (not in common.xml), extra CRC 0.
fn unknown_frame() -> Vec<u8> {
    let mut f = vec![0xFD, 3, 0, 0, 7, 255, 190, 0xDE, 0xBC, 0x0A, 1, 2, 3];
    let crc = mavlink::calculate_crc(&f[1..], 0);
    f.extend_from_slice(&crc.to_le_bytes());
    f
}

fn takeoff(sys: u8) -> Vec<u8> {
    encode(9, &command_long(sys, MavCmd::MAV_CMD_NAV_TAKEOFF, [0.0; 7]))
}

#[tokio::test]
async fn garbage_and_malformed_frames_do_not_disturb_the_stream() {
    let fleet = start(config(1, 10.0, [15.0, 0.0, 0.0, 0.0], "")).await;
    let mut c = Client::connect(addr_of(&fleet, 1)).await;
    let good = takeoff(1);
    let mut bad_crc = good.clone();
    let n = bad_crc.len();
    bad_crc[n - 2] ^= 0x5A;
    // One datagram: garbage, truncated frame, bad CRC, unknown id, a good frame, more garbage.
    let mut dgram = vec![0x00, 0x13, 0xFD, 0xFD, 0xFE, 0x42];
    dgram.extend_from_slice(&good[..good.len() / 2]);
    dgram.extend_from_slice(&bad_crc);
    dgram.extend_from_slice(&unknown_frame());
    dgram.extend_from_slice(&good);
    dgram.extend_from_slice(&[0xFD, 0xFF, 0xFF]);
    c.send_raw(&dgram).await;
    // Pure garbage datagrams, an empty one, and a truncated frame on its own.
    c.send_raw(&[0xFF; 300]).await;
    c.send_raw(&[]).await;
    c.send_raw(&good[..5]).await;
    let acks = count_acks(&mut c, Duration::from_millis(400)).await;
    assert_eq!(acks, 1, "exactly the one good COMMAND_LONG is answered");
    // Telemetry keeps flowing and commands still work.
    assert!(c
        .wait_for(Duration::from_secs(1), |_, m| matches!(
            m,
            MavMessage::GLOBAL_POSITION_INT(_)
        )
        .then_some(()))
        .await
        .is_some());
    assert_eq!(
        c.command(1, MavCmd::MAV_CMD_NAV_TAKEOFF, [0.0; 7]).await,
        MavResult::MAV_RESULT_UNSUPPORTED
    );
    let st = fleet.stats(1).unwrap_or_default();
    assert!(st.frames_bad >= 3, "{st:?}");
    assert_eq!(st.frames_unknown, 1, "{st:?}");
    fleet.shutdown().await;
}

async fn count_acks(c: &mut Client, window: Duration) -> usize {
    let deadline = tokio::time::Instant::now() + window;
    let mut acks = 0;
    while let Some((_, m)) = c
        .recv(deadline.saturating_duration_since(tokio::time::Instant::now()))
        .await
    {
        if matches!(m, MavMessage::COMMAND_ACK(_)) {
            acks += 1;
        }
    }
    acks
}

fn tcp_config() -> FleetConfig {
    let s = "speedup = 10.0\n[origin]\nlat_deg = 47.0\nlon_deg = 8.0\nalt_m = 400.0\n\
             [[vehicle]]\nsys_id = 3\nstate = [15.0, 0.0, 0.0, 0.0]\nendpoint = \"tcp:127.0.0.1:0\"\n";
    FleetConfig::from_toml_str(s).unwrap_or_else(|e| panic!("{e}"))
}

/// Reads from a (blocking) TCP stream until `n` messages of the wanted kind arrived or 3 s passed.
async fn tcp_read(stream: &std::net::TcpStream, want: fn(&MavMessage) -> bool, n: usize) -> usize {
    let stream = stream.try_clone().unwrap_or_else(|e| panic!("{e}"));
    let r = tokio::task::spawn_blocking(move || {
        let _ = stream.set_read_timeout(Some(Duration::from_secs(3)));
        let mut reader = mavlink::MavlinkReader::new(&stream);
        let mut found = 0;
        while found < n {
            match reader.read_message::<MavMessage>(mavlink::MavlinkVersion::V2) {
                Ok((_, m)) if want(&m) => found += 1,
                Ok(_) => {}
                Err(_) => break,
            }
        }
        found
    })
    .await;
    r.unwrap_or_else(|e| panic!("{e}"))
}

#[tokio::test]
async fn tcp_clients_get_the_stream_and_split_frames_are_reassembled() {
    let fleet = start(tcp_config()).await;
    let addr = addr_of(&fleet, 3);
    let a = std::net::TcpStream::connect(addr).unwrap_or_else(|e| panic!("{e}"));
    let b = std::net::TcpStream::connect(addr).unwrap_or_else(|e| panic!("{e}"));
    let _ = a.set_nodelay(true);
    let is_pos = |m: &MavMessage| matches!(m, MavMessage::GLOBAL_POSITION_INT(_));
    assert_eq!(tcp_read(&a, is_pos, 10).await, 10);
    assert_eq!(tcp_read(&b, is_pos, 10).await, 10);
    // Garbage then a command written a few bytes at a time.
    let mut bytes = vec![0x55, 0xFD, 0x01];
    bytes.extend_from_slice(&takeoff(3));
    for chunk in bytes.chunks(4) {
        (&a).write_all(chunk).unwrap_or_else(|e| panic!("{e}"));
        (&a).flush().unwrap_or_else(|e| panic!("{e}"));
    }
    let is_ack = |m: &MavMessage| matches!(m, MavMessage::COMMAND_ACK(x) if x.result == MavResult::MAV_RESULT_UNSUPPORTED);
    assert_eq!(tcp_read(&a, is_ack, 1).await, 1);
    // A client leaving does not hurt the other.
    drop(a);
    assert_eq!(tcp_read(&b, is_pos, 10).await, 10);
    fleet.shutdown().await;
}
