//! `flexsim`: the command line around the numerical core. Its arguments are in `args`, one
//! handler per command in `commands`; `fly`, `compare`, `rates`, `bench` and `devtools` are the
//! work behind them that needs the JSBSim bridge or the file system.

use std::io::IsTerminal;

use clap::Parser;
use tracing_subscriber::filter::{EnvFilter, LevelFilter};

mod args;
mod bench;
mod commands;
mod compare;
mod devtools;
mod fly;
mod rates;

use args::{Cli, Command};

fn main() {
    let cli = Cli::parse_from(undeprecated(std::env::args_os().collect()));
    // A daemon's session lines are its normal output; the analyses stay quiet unless asked.
    let default = if matches!(cli.command, Command::Serve(_) | Command::ServeNative(_)) {
        LevelFilter::INFO
    } else {
        LevelFilter::ERROR
    };
    let filter = EnvFilter::builder().with_default_directive(default.into()).from_env_lossy();
    tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_ansi(std::io::stderr().is_terminal())
        .with_writer(std::io::stderr)
        .init();
    if let Err(e) = commands::run(cli) {
        eprintln!("flexsim: error: {e:#}");
        std::process::exit(1);
    }
}

/// `serve --jsbsim-native ...`, the spelling of earlier releases, as `serve-native ...`, with a
/// warning; it goes in the next release.
fn undeprecated(mut argv: Vec<std::ffi::OsString>) -> Vec<std::ffi::OsString> {
    let serve = argv.iter().position(|a| a == "serve");
    let flag = argv.iter().position(|a| a == "--jsbsim-native");
    if let (Some(s), Some(f)) = (serve, flag)
        && s < f
    {
        eprintln!(
            "flexsim: warning: `serve --jsbsim-native` is deprecated and goes in the next release: use `flexsim \
                serve-native`"
        );
        argv.remove(f);
        argv[s] = "serve-native".into();
    }
    argv
}
