//! The network services: `serve` (the lockstep daemon) and `serve-native` (the listener for a
//! real-time host), each on a tokio runtime of its own.

use std::net::SocketAddr;
use std::path::PathBuf;
use std::time::Duration;

use anyhow::{Context, Result};

use flexsim::control::actuator::Actuators;
use flexsim::model::AircraftModel;
use flexsim::serve::daemon::{self, DaemonConfig};

use super::load;
use crate::args::*;

pub fn serve(dir: PathBuf, a: ServeArgs) -> Result<()> {
    let ServeArgs { bind, max_sessions, idle_timeout_s, idle, cache, control, stop_with_stdin } = a;
    let control = match &control {
        Some(path) => Some(super::control::law_for(&Actuators::load(&dir)?, path, None, None)?),
        None => None,
    };
    let idle_timeout = Duration::try_from_secs_f64(idle_timeout_s)
        .map_err(|_| anyhow::anyhow!("--idle-timeout-s {idle_timeout_s}: give a number of seconds > 0"))?;
    run_daemon(
        bind,
        DaemonConfig {
            aircraft_dir: dir,
            max_sessions,
            idle_timeout,
            wait: idle.daemon(),
            cache: cache.tolerance()?,
            compute_budget: true,
            control,
        },
        stop_with_stdin,
    )?;
    Ok(())
}

/// The daemon on its own tokio runtime: only this subcommand needs one.
fn run_daemon(bind: SocketAddr, config: DaemonConfig, stop_with_stdin: bool) -> Result<()> {
    config.check()?;
    if AircraftModel::available(&config.aircraft_dir).is_empty() {
        anyhow::bail!(
            "no configurations under {}: run from the repository root or pass --aircraft-dir",
            config.aircraft_dir.display()
        );
    }
    if !bind.ip().is_loopback() {
        tracing::warn!(%bind, "listening beyond loopback: anyone who can reach this address can open sessions");
    }
    let runtime =
        tokio::runtime::Builder::new_current_thread().enable_all().build().context("starting the tokio runtime")?;
    runtime.block_on(async {
        let interrupted = ctrl_c();
        let socket = tokio::net::UdpSocket::bind(bind).await.with_context(|| {
            format!(
                "cannot listen on UDP {bind}: is another `flexsim serve` using it? pass --bind \
                127.0.0.1:PORT with a free port (0 picks one)"
            )
        })?;
        println!("flexsim serve: listening on {}", socket.local_addr()?);
        let shutdown = async move {
            if stop_with_stdin {
                tokio::select! {
                    () = interrupted => {}
                    () = stdin_closed() => {}
                }
            } else {
                interrupted.await;
            }
        };
        daemon::run(socket, config, shutdown).await?;
        Ok(())
    })
}

/// Resolves when standard input ends: the program that started this daemon with a pipe there
/// has gone, however it went (a SIGKILL runs none of its clean-up, but the kernel closes its
/// end of the pipe). Read on a thread of its own, not the runtime's blocking pool, whose
/// shutdown would wait for a read that may never end.
async fn stdin_closed() {
    use std::io::Read;
    let (closed, on_close) = tokio::sync::oneshot::channel::<()>();
    std::thread::spawn(move || {
        let mut stdin = std::io::stdin().lock();
        let mut sink = [0u8; 256];
        loop {
            match stdin.read(&mut sink) {
                Ok(0) => break,
                Ok(_) => {}
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                Err(e) => {
                    tracing::warn!(error = %e, "standard input unreadable: taken as closed");
                    break;
                }
            }
        }
        let _ = closed.send(());
    });
    let _ = on_close.await;
    tracing::info!("standard input closed: the program that started this daemon has gone; shutting down");
}

/// The native listener on its own tokio runtime.
pub fn serve_native(dir: PathBuf, args: ServeNativeArgs) -> Result<()> {
    let (exchange, record) = native_exchange(&dir, &args)?;
    let runtime =
        tokio::runtime::Builder::new_current_thread().enable_all().build().context("starting the tokio runtime")?;
    runtime.block_on(async { listen_native(args.listen, args.reply, exchange, record, ctrl_c()).await })
}

/// The listener's state and its record file, as `serve-native` sets them up.
pub fn native_exchange(
    dir: &std::path::Path,
    args: &ServeNativeArgs,
) -> Result<(flexsim::serve::native::Exchange, Option<Box<dyn std::io::Write + Send>>)> {
    let m = load(dir, &args.conf)?;
    let zeta = args.damping.resolve(&m)?;
    let control = match &args.control {
        Some(path) => Some(super::control::law_for(&Actuators::load(dir)?, path, Some(&m), None)?),
        None => None,
    };
    let config = flexsim::serve::native::NativeConfig {
        model: std::sync::Arc::new(m),
        zeta,
        level: args.level.into(),
        reply_to: args.reply,
        control,
    };
    let exchange = flexsim::serve::native::Exchange::new(config, std::time::Instant::now())?;
    let record: Option<Box<dyn std::io::Write + Send>> = match &args.record {
        Some(path) => {
            if let Some(parent) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
                std::fs::create_dir_all(parent).with_context(|| format!("creating {}", parent.display()))?;
            }
            let file =
                std::fs::File::create(path).with_context(|| format!("creating the record {}", path.display()))?;
            Some(Box::new(std::io::BufWriter::new(file)))
        }
        None => None,
    };
    if !args.listen.ip().is_loopback() {
        tracing::warn!(listen = %args.listen, "listening beyond loopback: anyone who can reach this address can feed \
            the flexible model");
    }
    Ok((exchange, record))
}

/// Serves the host on `listen` until `shutdown` resolves.
pub async fn listen_native(
    listen: SocketAddr,
    reply: SocketAddr,
    exchange: flexsim::serve::native::Exchange,
    record: Option<Box<dyn std::io::Write + Send>>,
    shutdown: impl std::future::Future<Output = ()>,
) -> Result<()> {
    let socket = tokio::net::UdpSocket::bind(listen).await.with_context(|| {
        format!(
            "cannot listen on UDP {listen}: is another listener using it? pass --listen \
            127.0.0.1:PORT with the port of the host's <output>"
        )
    })?;
    println!("flexsim serve-native: listening on {}, replying to {reply}", socket.local_addr()?);
    flexsim::serve::native::run(socket, exchange, record, shutdown).await?;
    Ok(())
}

/// Resolves on Ctrl-C. The handler is in place once this returns, so that a service made to say
/// it listens only after calling it stops cleanly on a Ctrl-C right after that line (not by the
/// signal's default action). If it cannot be installed the service runs on (until killed)
/// rather than stopping at once. Called in the runtime.
fn ctrl_c() -> impl std::future::Future<Output = ()> {
    let interrupt = tokio::signal::unix::signal(tokio::signal::unix::SignalKind::interrupt());
    async move {
        match interrupt {
            Ok(mut interrupt) => {
                interrupt.recv().await;
                tracing::info!("Ctrl-C: shutting down");
            }
            Err(e) => {
                tracing::warn!(error = %e, "no Ctrl-C handler; stop the daemon with a signal");
                std::future::pending::<()>().await;
            }
        }
    }
}
