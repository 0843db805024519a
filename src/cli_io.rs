//! Standard output for the command line. `println!` panics when the reader
//! has gone (`hemi info | head -1`); [`out`] ends the program quietly instead,
//! as a command-line tool should.

use std::io::Write;

/// Writes `text` and a newline to stdout; exits with status 0 if the pipe is closed.
pub fn out(text: &str) {
    let mut stdout = std::io::stdout().lock();
    let written = writeln!(stdout, "{text}").and_then(|_| stdout.flush());
    if let Err(e) = written {
        if e.kind() == std::io::ErrorKind::BrokenPipe {
            std::process::exit(0);
        }
        eprintln!("hemi: error: writing to standard output: {e}");
        std::process::exit(1);
    }
}
