//! Command-line plumbing shared by `hemi`'s subcommands: standard output
//! (`println!` panics when the reader has gone, `hemi info | head -1`; [`out`]
//! ends the program quietly instead) and the `R,G,B` flag parser.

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

/// `--sky R,G,B` (or one value for all three): finite, non-negative numbers.
pub fn parse_rgb(s: &str) -> Result<[f32; 3], String> {
    let parts: Vec<f32> = s
        .split(',')
        .map(|p| {
            p.trim()
                .parse::<f32>()
                .map_err(|_| format!("'{p}' is not a number"))
        })
        .collect::<Result<_, _>>()?;
    match parts.as_slice() {
        [r, g, b] if parts.iter().all(|c| c.is_finite() && *c >= 0.0) => Ok([*r, *g, *b]),
        [_, _, _] => Err("components must be finite and non-negative".into()),
        [v] if v.is_finite() && *v >= 0.0 => Ok([*v; 3]),
        _ => Err("expected R,G,B".into()),
    }
}
