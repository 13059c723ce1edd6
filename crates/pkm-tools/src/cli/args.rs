//! A small command-line option parser: `--name value` pairs and `--flag`s, with errors
//! that name the option and its value.

use pkm_core::error::{Error, Result};
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::str::FromStr;

/// The mass option of a command: `--mass-ratio R` or `--platform-mass KG`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum MassOption {
    /// r = M/m.
    Ratio(f64),
    /// Platform + spindle mass (kg).
    Platform(f64),
}

/// The options given to one command.
#[derive(Debug, Default)]
pub struct Args {
    values: BTreeMap<String, String>,
    flags: Vec<String>,
}

impl Args {
    /// Parses `args`; `flags` lists the options that take no value.
    pub fn parse(args: &[String], flags: &[&str]) -> Result<Args> {
        let mut out = Args::default();
        let mut i = 0;
        while i < args.len() {
            let a = &args[i];
            if !a.starts_with("--") {
                return Err(Error::parameter(
                    "argument",
                    format!("'{a}'"),
                    "expected an option --name",
                ));
            }
            let (name, inline) = match a.split_once('=') {
                Some((n, v)) => (n.to_string(), Some(v.to_string())),
                None => (a.clone(), None),
            };
            if flags.contains(&name.as_str()) {
                if inline.is_some() {
                    return Err(Error::parameter(&name, a, "is a flag and takes no value"));
                }
                out.flags.push(name);
                i += 1;
                continue;
            }
            let value = match inline {
                Some(v) => v,
                None => {
                    i += 1;
                    args.get(i)
                        .cloned()
                        .ok_or_else(|| Error::parameter(&name, "(missing)", "needs a value"))?
                }
            };
            if out.values.insert(name.clone(), value).is_some() {
                return Err(Error::parameter(
                    &name,
                    "(repeated)",
                    "given more than once",
                ));
            }
            i += 1;
        }
        Ok(out)
    }

    /// Removes and parses `--name`, if given.
    pub fn take<T: FromStr>(&mut self, name: &str) -> Result<Option<T>> {
        match self.values.remove(name) {
            None => Ok(None),
            Some(v) => v
                .parse()
                .map(Some)
                .map_err(|_| Error::parameter(name, format!("'{v}'"), "cannot be parsed")),
        }
    }

    /// Removes and parses a finite `--name` number, if given.
    pub fn take_f64(&mut self, name: &str) -> Result<Option<f64>> {
        match self.take::<f64>(name)? {
            Some(v) if !v.is_finite() => Err(Error::parameter(name, v, "must be finite")),
            other => Ok(other),
        }
    }

    /// Removes and parses `--name`, if given, into `setting` (kept as it is otherwise).
    pub fn take_into<T: FromStr>(&mut self, name: &str, setting: &mut T) -> Result<()> {
        if let Some(v) = self.take(name)? {
            *setting = v;
        }
        Ok(())
    }

    /// Removes a finite `--name` number, if given, into `setting` (kept as it is
    /// otherwise).
    pub fn take_f64_into(&mut self, name: &str, setting: &mut f64) -> Result<()> {
        if let Some(v) = self.take_f64(name)? {
            *setting = v;
        }
        Ok(())
    }

    /// Whether the flag was given (removing it).
    pub fn flag(&mut self, name: &str) -> bool {
        let n = self.flags.len();
        self.flags.retain(|f| f != name);
        self.flags.len() != n
    }

    /// Removes `--mass-ratio` or `--platform-mass` (at most one of them may be given).
    pub fn take_mass(&mut self) -> Result<Option<MassOption>> {
        let r = self.take_f64("--mass-ratio")?;
        let pm = self.take_f64("--platform-mass")?;
        match (r, pm) {
            (Some(_), Some(_)) => Err(Error::parameter(
                "--mass-ratio",
                "(with --platform-mass)",
                "give either --mass-ratio or --platform-mass, not both",
            )),
            (Some(r), None) => Ok(Some(MassOption::Ratio(r))),
            (None, Some(m)) => Ok(Some(MassOption::Platform(m))),
            (None, None) => Ok(None),
        }
    }

    /// Removes `--pose θ1,θ2,θ3,d1,d2,d3` (degrees, metres), if given, as q_a in rad, m.
    pub fn take_pose(&mut self) -> Result<Option<[f64; 6]>> {
        let Some(text) = self.take::<String>("--pose")? else {
            return Ok(None);
        };
        let bad = |why: &str| {
            Error::parameter(
                "--pose",
                format!("'{text}'"),
                format!("{why}; expected θ1,θ2,θ3,d1,d2,d3 (degrees, m)"),
            )
        };
        let v: Vec<f64> = text
            .split(',')
            .map(|x| x.trim().parse::<f64>())
            .collect::<std::result::Result<_, _>>()
            .map_err(|_| bad("not a list of numbers"))?;
        if v.len() != 6 {
            return Err(bad(&format!("has {} values, not 6", v.len())));
        }
        if v.iter().any(|x| !x.is_finite()) {
            return Err(bad("has a non-finite value"));
        }
        Ok(Some(std::array::from_fn(|k| {
            if k < 3 { v[k].to_radians() } else { v[k] }
        })))
    }

    /// Removes `--from`, `--to` and `--points` of a sweep over r, overwriting the
    /// defaults given.
    pub fn take_range(&mut self, from: &mut f64, to: &mut f64, points: &mut usize) -> Result<()> {
        self.take_f64_into("--from", from)?;
        self.take_f64_into("--to", to)?;
        self.take_into("--points", points)
    }

    /// Removes the required `--out DIR` of `command`.
    pub fn take_out(&mut self, command: &str) -> Result<PathBuf> {
        Ok(self
            .take::<String>("--out")?
            .ok_or_else(|| {
                Error::parameter(
                    "--out",
                    "(missing)",
                    format!("{command} needs an output directory --out DIR"),
                )
            })?
            .into())
    }

    /// Errors on any option that no command consumed.
    pub fn finish(self) -> Result<()> {
        if let Some((k, v)) = self.values.into_iter().next() {
            return Err(Error::parameter(
                k,
                format!("'{v}'"),
                "unknown option for this command",
            ));
        }
        if let Some(f) = self.flags.into_iter().next() {
            return Err(Error::parameter(
                f,
                "(flag)",
                "unknown option for this command",
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn v(s: &[&str]) -> Vec<String> {
        s.iter().map(|x| x.to_string()).collect()
    }

    #[test]
    fn parses_values_and_flags() {
        let mut a = Args::parse(
            &v(&["--mass-ratio", "0.5", "--json", "--modes=3"]),
            &["--json"],
        )
        .unwrap();
        assert_eq!(a.take_f64("--mass-ratio").unwrap(), Some(0.5));
        assert_eq!(a.take::<usize>("--modes").unwrap(), Some(3));
        assert!(a.flag("--json"));
        a.finish().unwrap();
    }

    #[test]
    fn errors_name_the_option() {
        let e = Args::parse(&v(&["--modes"]), &[]).unwrap_err().to_string();
        assert!(e.contains("--modes"), "{e}");
        let mut a = Args::parse(&v(&["--modes", "x"]), &[]).unwrap();
        let e = a.take::<usize>("--modes").unwrap_err().to_string();
        assert!(e.contains("--modes") && e.contains("'x'"), "{e}");
        let a = Args::parse(&v(&["--bogus", "1"]), &[]).unwrap();
        assert!(a.finish().unwrap_err().to_string().contains("--bogus"));
        let mut a = Args::parse(&v(&["--E", "nan"]), &[]).unwrap();
        assert!(a.take_f64("--E").is_err());
        assert!(Args::parse(&v(&["stray"]), &[]).is_err());
    }
}
