//! `cellc gen`: print a generated, valid cell (the generator is `cellc::generate`).

use std::io::Write;

use codespan_reporting::term::termcolor::WriteColor;

use crate::common::usage_error;
use cellc::generate::{self, GenOptions};

#[derive(clap::Args, Debug)]
pub struct Args {
    /// Number of robots (1 to 64)
    #[arg(long, default_value_t = 4)]
    pub robots: usize,
    /// Number of tasks (1 to 2000)
    #[arg(long, default_value_t = 12)]
    pub tasks: usize,
    /// Seed of the generator: the same seed gives the same cell
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Interruption probability of every robot, in [0, 1]
    #[arg(long, default_value_t = 0.0)]
    pub interrupt: f64,
    /// Real robot models: a line of ABB IRB 6640 spot welders from the URDF files
    /// shipped in examples/robots, instead of capsule arms
    #[arg(long)]
    pub urdf: bool,
    /// With --urdf: the folder of the shipped robot models (examples/robots) as the
    /// generated file names it, relative to the folder the file is written to, or
    /// absolute
    #[arg(long, default_value = "robots", requires = "urdf")]
    pub models: String,
}

pub fn run(a: &Args, stdout: &mut dyn Write, stderr: &mut dyn WriteColor) -> i32 {
    let opts = GenOptions {
        robots: a.robots,
        tasks: a.tasks,
        seed: a.seed,
        interrupt: a.interrupt,
    };

    let text = if a.urdf {
        generate::generate_urdf(&opts, &a.models)
    } else {
        generate::generate(&opts)
    };
    match text {
        Ok(text) => {
            let _ = write!(stdout, "{text}");
            0
        }
        Err(msg) => usage_error(stderr, &msg),
    }
}
