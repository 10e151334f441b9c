//! The Foxglove live view that `run --foxglove` starts.

use anyhow::Result;
use mocas_host::bridge::Bridge;
use mocas_host::config::Config;
use std::net::SocketAddr;

/// The running view (nothing without the `foxglove` feature).
#[cfg(feature = "foxglove")]
pub type View = mocas_host::output::foxglove::LiveView;
/// The running view (nothing without the `foxglove` feature).
#[cfg(not(feature = "foxglove"))]
pub type View = ();

/// Starts the view on `address`, and says where it is.
#[cfg(feature = "foxglove")]
pub async fn start(address: SocketAddr, config: &Config, bridge: &Bridge) -> Result<View> {
    use anyhow::Context as _;
    if !address.ip().is_loopback() {
        tracing::warn!("the Foxglove view listens on {address}, not on loopback: anyone who reaches it sees the cover");
    }
    let view = View::start(
        address,
        config.geometry.clone(),
        bridge.tactile.clone(),
        bridge.control.clone(),
        bridge.robot.clone(),
    )
    .await
    .context("cannot start the Foxglove view")?;
    eprintln!("Foxglove: ws://{} (Open connection → Foxglove WebSocket)", view.address);
    Ok(view)
}

/// Without the `foxglove` feature there is no view to start.
#[cfg(not(feature = "foxglove"))]
pub async fn start(_: SocketAddr, _: &Config, _: &Bridge) -> Result<View> {
    anyhow::bail!("this build has no Foxglove view (cargo feature `foxglove`)")
}

/// Stops the view.
pub async fn stop(view: View) {
    #[cfg(feature = "foxglove")]
    view.stop().await;
    #[cfg(not(feature = "foxglove"))]
    let () = view;
}
