//! Where idx finds its files: an environment variable names one, else the installed Python package
//! holds it (the wheel: `site-packages/idx/share/…`, beside `idx/bin/idx`), else a checkout does
//! (the working directory, or the checkout whose `target/` holds this binary). No path of the
//! machine that built idx is compiled in, so an installed idx never looks there.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

/// The file that marks an installed package's directory; `make wheel` writes it.
pub const PACKAGE_MARKER: &str = "share/package.json";

/// Where a file was found.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Source {
    Env(&'static str),
    Package,
    Checkout,
}

impl std::fmt::Display for Source {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Source::Env(var) => write!(f, "from ${var}"),
            Source::Package => write!(f, "in the installed package"),
            Source::Checkout => write!(f, "in the checkout"),
        }
    }
}

/// A file or directory, and where it was found.
#[derive(Clone, Debug)]
pub struct Found {
    pub path: PathBuf,
    pub source: Source,
}

/// Where one of idx's parts may be: each place is tried in this order.
pub struct Part<'a> {
    /// An environment variable that names the path; it is never silently replaced.
    pub env: Option<&'static str>,
    /// The path inside the installed package's directory.
    pub package: Option<&'a str>,
    /// The path inside a checkout.
    pub checkout: Option<&'a str>,
}

impl Part<'_> {
    /// The places this part may be, in the order they are tried.
    pub fn candidates(&self) -> Vec<Found> {
        if let Some(var) = self.env {
            if let Some(path) = std::env::var_os(var) {
                return vec![Found {
                    path: PathBuf::from(path),
                    source: Source::Env(var),
                }];
            }
        }
        let packaged = self
            .package
            .zip(package_dir())
            .map(|(relative, dir)| Found {
                path: dir.join(relative),
                source: Source::Package,
            });
        let checkouts = self.checkout.into_iter().flat_map(|relative| {
            checkout_dirs().into_iter().map(move |dir| Found {
                path: dir.join(relative),
                source: Source::Checkout,
            })
        });
        packaged.into_iter().chain(checkouts).collect()
    }

    /// The first candidate that exists, or every path that was tried.
    pub fn find(&self) -> Result<Found, Vec<PathBuf>> {
        let candidates = self.candidates();
        match candidates.iter().find(|c| c.path.exists()) {
            Some(found) => Ok(found.clone()),
            None => Err(candidates.into_iter().map(|c| c.path).collect()),
        }
    }
}

static PACKAGE_DIR: OnceLock<Option<PathBuf>> = OnceLock::new();

/// Records the installed package's directory; the Python package calls this when it is imported,
/// since the interpreter, not idx, is then the executable.
pub fn set_package_dir(dir: PathBuf) {
    let _ = PACKAGE_DIR.set(Some(dir).filter(|d| d.join(PACKAGE_MARKER).is_file()));
}

/// The installed package's directory (`site-packages/idx`), where this process runs from one.
pub fn package_dir() -> Option<&'static Path> {
    PACKAGE_DIR
        .get_or_init(|| {
            let exe = std::env::current_exe().ok()?.canonicalize().ok()?;
            // The wheel puts the binary at idx/bin/idx.
            let dir = exe.parent()?.parent()?;
            dir.join(PACKAGE_MARKER)
                .is_file()
                .then(|| dir.to_path_buf())
        })
        .as_deref()
}

/// The `site-packages` directory the installed package sits in: its dependencies' files (the PJRT
/// plugins) are there.
pub fn site_packages() -> Option<&'static Path> {
    package_dir().and_then(Path::parent)
}

/// The checkouts to look in: the working directory, then the checkout this binary was built in
/// (found from the binary's own path, `<checkout>/target/<profile>/…`).
fn checkout_dirs() -> Vec<PathBuf> {
    static BUILT_IN: OnceLock<Option<PathBuf>> = OnceLock::new();
    let built_in = BUILT_IN.get_or_init(|| {
        let exe = std::env::current_exe().ok()?.canonicalize().ok()?;
        exe.ancestors()
            .skip(1)
            .take(4)
            .find(|dir| dir.join("Cargo.toml").is_file() && dir.join("jax_export").is_dir())
            .map(Path::to_path_buf)
    });
    let mut dirs = vec![PathBuf::from(".")];
    dirs.extend(built_in.clone());
    dirs
}

/// The places a checkout's `relative` may be, in the order they are tried.
pub fn candidates(relative: &str) -> Vec<PathBuf> {
    checkout_dirs()
        .into_iter()
        .map(|dir| dir.join(relative))
        .collect()
}

/// The first of [`candidates`] that exists.
pub fn locate(relative: &str) -> Option<PathBuf> {
    candidates(relative).into_iter().find(|p| p.exists())
}

/// Paths tried, for an error message: `a, b, c`.
pub fn list_paths(paths: &[PathBuf]) -> String {
    let shown: Vec<String> = paths.iter().map(|p| p.display().to_string()).collect();
    shown.join(", ")
}

/// The Python that runs idx's exporter and JAX checks: `$IDX_PYTHON` (the `idx` command sets it to
/// the interpreter it was started from), else the installed package's venv, else the checkout's
/// `.venv`.
pub fn python() -> Result<Found, Vec<PathBuf>> {
    if std::env::var_os("IDX_PYTHON").is_none() {
        if let Some(found) = package_venv_python() {
            return Ok(found);
        }
    }
    Part {
        env: Some("IDX_PYTHON"),
        package: None,
        checkout: Some(".venv/bin/python"),
    }
    .find()
}

/// The Python of the venv the installed package sits in (`<venv>/lib/python3.X/site-packages`).
fn package_venv_python() -> Option<Found> {
    let venv = site_packages()?.parent()?.parent()?.parent()?;
    let python = venv.join("bin/python");
    python.exists().then_some(Found {
        path: python,
        source: Source::Package,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_unset_variable_falls_through_to_the_checkout() {
        let part = Part {
            env: Some("IDX_TEST_UNSET_VARIABLE"),
            package: Some("share/nothing"),
            checkout: Some("Cargo.toml"),
        };
        let found = part.find().unwrap();
        assert_eq!(found.source, Source::Checkout);
        assert!(found.path.ends_with("Cargo.toml"));
    }

    #[test]
    fn a_missing_part_names_every_place_tried() {
        let part = Part {
            env: None,
            package: None,
            checkout: Some("no/such/file"),
        };
        let looked = part.find().unwrap_err();
        assert!(!looked.is_empty());
        assert!(looked.iter().all(|p| p.ends_with("no/such/file")));
    }
}
