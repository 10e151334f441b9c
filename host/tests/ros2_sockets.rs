//! `mocas run --ros2` binds its DDS sockets to the configured network only
//! and joins multicast on that interface alone. Runs inside a network
//! namespace this test creates, with loopback and a veth pair (both ends in
//! the namespace, TEST-NET-1 addresses), so no traffic reaches a real
//! interface. Needs root and iproute2 (`ip`, `ss`).
#![cfg(feature = "ros2")]

use std::net::Ipv4Addr;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// The SPDP multicast group (DDSI-RTPS 2.3, 9.6.1.4.1).
const DDS_GROUP: Ipv4Addr = Ipv4Addr::new(239, 255, 0, 1);

#[path = "support/netns.rs"]
mod netns;

use netns::Namespace;

/// A namespace with loopback and, as a robot PC has, a second interface
/// (a veth pair, both ends inside): DDS must leave it alone unless it is
/// the configured one.
fn namespace_with_veth(tag: &str) -> Namespace {
    let ns = Namespace::create(&format!("sock-{tag}"));
    for args in [
        &["link", "add", "v0", "type", "veth", "peer", "name", "v1"][..],
        &["addr", "add", "192.0.2.1/24", "dev", "v0"],
        &["addr", "add", "192.0.2.2/24", "dev", "v1"],
        &["link", "set", "v0", "up"],
        &["link", "set", "v1", "up"],
    ] {
        ns.ip(args);
    }
    ns
}

struct Publisher(Child);

impl Drop for Publisher {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// The local addresses of `pid`'s UDP sockets, from `ss` in the namespace.
fn udp_sockets(ns: &Namespace, pid: u32) -> Sockets {
    let out = ns.command("ss").args(["-uapnH"]).output().expect("ss (iproute2)");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let text = String::from_utf8_lossy(&out.stdout).into_owned();
    let tag = format!("pid={pid},");
    text.lines()
        .filter(|l| l.contains(&tag))
        .map(|l| {
            // State Recv-Q Send-Q Local:Port Peer:Port Process
            let local = l.split_whitespace().nth(3).expect("a local address column");
            let (addr, port) = local.rsplit_once(':').expect("address:port");
            (addr.to_string(), port.parse().expect("a port"))
        })
        .collect()
}

/// Multicast groups joined per interface, from /proc/PID/net/igmp (the
/// namespace's view).
fn igmp_groups(pid: u32) -> Groups {
    let text = std::fs::read_to_string(format!("/proc/{pid}/net/igmp")).unwrap();
    let mut out = Vec::new();
    let mut device = String::new();
    for line in text.lines().skip(1) {
        if !line.starts_with(char::is_whitespace) {
            // "1\tlo        :     2      V3"
            device = line.split_whitespace().nth(1).unwrap_or_default().to_string();
        } else if let Some(hex) = line.split_whitespace().next() {
            // The group in host byte order, as hex (little-endian here).
            let v = u32::from_str_radix(hex, 16).unwrap();
            out.push((device.clone(), Ipv4Addr::from(v.swap_bytes())));
        }
    }
    out
}

/// Local (address, port) of each UDP socket.
type Sockets = Vec<(String, u16)>;
/// (interface, group) of each multicast membership.
type Groups = Vec<(String, Ipv4Addr)>;

/// Starts the publisher with `networks`, waits for its DDS sockets and
/// returns what it bound and joined.
fn bound_and_joined(tag: &str, domain: u16, networks: &str) -> (Sockets, Groups) {
    let ns = namespace_with_veth(tag);
    let dir = tempfile::tempdir().unwrap();
    let config = dir.path().join("ros2.toml");
    std::fs::write(
        &config,
        format!("[ros2]\ndomain_id = {domain}\nnetworks = {networks}\n"),
    )
    .unwrap();
    let child = ns
        .command(env!("CARGO_BIN_EXE_mocas"))
        .args(["run", "--ros2", "--duration", "20", "--json", "--rate", "1", "--config"])
        .arg(&config)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let publisher = Publisher(child);
    // `ip netns exec` execs the program: the child's pid is mocas's.
    let pid = publisher.0.id();
    // The well-known ports: 7400 + 250·domain (+1 user multicast, +10/+11
    // unicast for participant 0; DDSI-RTPS 2.3, 9.6.1.1).
    let base = 7400 + 250 * domain;
    let started = Instant::now();
    loop {
        let sockets = udp_sockets(&ns, pid);
        let ports: Vec<u16> = sockets.iter().map(|s| s.1).collect();
        if [base, base + 1, base + 10, base + 11].iter().all(|p| ports.contains(p)) && sockets.len() >= 6 {
            // One more look once the sender's sockets are surely there.
            std::thread::sleep(Duration::from_millis(300));
            let sockets = udp_sockets(&ns, pid);
            return (sockets, igmp_groups(pid));
        }
        assert!(
            started.elapsed() < Duration::from_secs(15),
            "no DDS sockets after 15 s: {sockets:?}"
        );
        std::thread::sleep(Duration::from_millis(100));
    }
}

#[test]
fn dds_binds_to_loopback_only_by_default() {
    let (sockets, groups) = bound_and_joined("lo", 49, "[\"127.0.0.1\"]");
    println!("sockets: {sockets:?}\ngroups: {groups:?}");
    let base = 7400 + 250 * 49;
    for (addr, port) in &sockets {
        if *port == base || *port == base + 1 {
            // The multicast listeners: bound to the group, not to 0.0.0.0.
            assert_eq!(addr, &DDS_GROUP.to_string(), "port {port}: {sockets:?}");
        } else {
            assert_eq!(addr, "127.0.0.1", "port {port}: {sockets:?}");
        }
    }
    // Multicast joined on loopback only.
    let dds: Vec<&String> = groups.iter().filter(|g| g.1 == DDS_GROUP).map(|g| &g.0).collect();
    assert_eq!(dds, ["lo"], "{groups:?}");
}

#[test]
fn dds_binds_to_the_configured_interface() {
    let (sockets, groups) = bound_and_joined("v0", 50, "[\"192.0.2.1\"]");
    println!("sockets: {sockets:?}\ngroups: {groups:?}");
    let base = 7400 + 250 * 50;
    for (addr, port) in &sockets {
        let expected = if *port == base || *port == base + 1 {
            DDS_GROUP.to_string()
        } else {
            "192.0.2.1".to_string()
        };
        assert_eq!(addr, &expected, "port {port}: {sockets:?}");
    }
    let dds: Vec<&String> = groups.iter().filter(|g| g.1 == DDS_GROUP).map(|g| &g.0).collect();
    assert_eq!(dds, ["v0"], "{groups:?}");
}

#[test]
fn more_than_one_network_is_refused_with_the_reason() {
    let dir = tempfile::tempdir().unwrap();
    let config = dir.path().join("ros2.toml");
    std::fs::write(&config, "[ros2]\nnetworks = [\"127.0.0.1\", \"192.0.2.1\"]\n").unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_mocas"))
        .args(["run", "--ros2", "--duration", "1", "--config"])
        .arg(&config)
        .output()
        .unwrap();
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("ros2.networks"), "{stderr}");
    assert!(stderr.contains("exactly one IPv4 address"), "{stderr}");
}

#[test]
fn every_interface_is_an_explicit_choice() {
    // `0.0.0.0` asks for RustDDS's own default: every interface.
    let (sockets, groups) = bound_and_joined("all", 51, "[\"0.0.0.0\"]");
    println!("sockets: {sockets:?}\ngroups: {groups:?}");
    let base = 7400 + 250 * 51;
    for port in [base, base + 1, base + 10, base + 11] {
        assert!(sockets.contains(&("0.0.0.0".to_string(), port)), "{port}: {sockets:?}");
    }
    let dds: Vec<&String> = groups.iter().filter(|g| g.1 == DDS_GROUP).map(|g| &g.0).collect();
    assert!(dds.contains(&&"v0".to_string()), "{groups:?}");
}
