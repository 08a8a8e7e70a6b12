//! `lemo`: the command-line tool. Each subcommand lives in its own `cmd_*.rs` module.

use std::process::ExitCode;

use clap::{Parser, Subcommand};

mod cmd_body;

#[derive(Parser, Debug)]
#[command(name = "lemo", version, about = "LEMO: 4D human body capture with learned motion priors")]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand, Debug)]
enum Cmd {
    /// SMPL-X body model tools.
    #[command(subcommand)]
    Body(cmd_body::BodyCmd),
}

fn main() -> ExitCode {
    tracing_subscriber::fmt()
        .with_env_filter(tracing_subscriber::EnvFilter::try_from_env("LEMO_LOG").unwrap_or_else(|_| "info".into()))
        .with_writer(std::io::stderr)
        .init();
    let cli = Cli::parse();
    let result = match cli.cmd {
        Cmd::Body(c) => cmd_body::run(c),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
