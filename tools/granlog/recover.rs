//! `granlog recover IN OUT`: turn an unfinished log into a finalized one.

use std::path::PathBuf;

use clap::Args;

use granlog::analysis::recover::{recover as recover_log, Recovery};
use granlog::Result;

use crate::Outcome;

#[derive(Args)]
pub struct RecoverArgs {
    /// The unfinished log (left untouched).
    input: PathBuf,
    /// The finalized copy to write.
    output: PathBuf,
    /// Overwrite OUTPUT if it exists.
    #[arg(long)]
    force: bool,
}

pub fn recover(args: RecoverArgs) -> Result<Outcome> {
    match recover_log(&args.input, &args.output, args.force)? {
        Recovery::AlreadyComplete => {
            crate::outln!(
                "{} is complete (finalized, with its end message): nothing to recover",
                args.input.display()
            );
        }
        Recovery::Recovered(r) => {
            crate::outln!(
                "{}: {} (run indices {}..{}), {}, {}, up to t = {}",
                args.output.display(),
                crate::plural(r.collisions, "collision record"),
                r.first_collision,
                r.first_collision + r.collisions,
                crate::plural(r.snapshots, "snapshot"),
                crate::plural(r.samples, "energy sample"),
                r.last_time
            );
            if !r.damage.is_empty() {
                crate::outln!("the unfinished log ends in damage: {}", r.damage);
            }
            crate::outln!("lost: {}", r.lost());
            if r.end_written {
                crate::outln!("end message written: stop_reason recovered");
            } else {
                crate::outln!("the run's own end message was there; only the file was unfinished");
            }
        }
    }
    Ok(Outcome::Ok)
}
