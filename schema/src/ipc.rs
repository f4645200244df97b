//! Where the iceoryx2 resources of a prfit service live: a private, owner-checked root directory
//! and a per-user file prefix, the same for the server and every client (schema/README.md §1.1).
//!
//! iceoryx2's defaults put its service and node directories under `/tmp/iceoryx2/` and name its
//! shared-memory files `iox2_…`, shared by every user of the machine: another local user could
//! create, hold or break them. prfit instead uses
//!
//! * the root directory `$PRFIT_IPC_ROOT` if set, else `/tmp/prfit-<uid>/`, created with mode
//!   0700 if missing and refused unless it is a directory owned by the current user that no
//!   other user can write or enter (a symbolic link is refused as well);
//! * the prefix `prfit<uid>_` for the files iceoryx2 creates (shared memory in `/dev/shm`).
//!
//! The root does not depend on `$TMPDIR` or `$XDG_RUNTIME_DIR` on purpose: a server started by
//! a service manager and a client in a login shell must agree on it without configuration.

use std::fs;
use std::io;
use std::os::unix::fs::{DirBuilderExt, MetadataExt, PermissionsExt};
use std::path::{Path, PathBuf};

use iceoryx2::config::Config;
use iceoryx2::prelude::SemanticString;
use iceoryx2_bb_system_types::file_name::FileName;
use iceoryx2_bb_system_types::path::Path as IoxPath;

/// Environment variable that overrides the iceoryx2 root directory of server and clients.
pub const IPC_ROOT_ENV: &str = "PRFIT_IPC_ROOT";

/// Why the private iceoryx2 configuration could not be set up.
#[derive(Debug, thiserror::Error)]
pub enum IpcRootError {
    /// The current user id could not be determined (`/proc/self` unreadable).
    #[error("cannot determine the current user id from /proc/self: {0}")]
    Uid(#[source] io::Error),
    /// The root directory could not be created or inspected.
    #[error("iceoryx2 root {path}: {source}")]
    Io {
        /// Root directory.
        path: PathBuf,
        /// Underlying error.
        #[source]
        source: io::Error,
    },
    /// The root exists but is not a private directory of the current user.
    #[error(
        "iceoryx2 root {path} is not private: {reason} (it must be a directory owned by uid {uid} \
         with mode 0700; remove it or set {IPC_ROOT_ENV} to another directory)"
    )]
    NotPrivate {
        /// Root directory.
        path: PathBuf,
        /// What is wrong with it.
        reason: String,
        /// The current user id.
        uid: u32,
    },
    /// The path is not usable as an iceoryx2 path (too long, invalid characters).
    #[error("iceoryx2 root {0:?} is not a valid iceoryx2 path (absolute, at most 255 bytes)")]
    InvalidPath(PathBuf),
}

/// The current user id (owner of `/proc/self`).
pub fn current_uid() -> Result<u32, IpcRootError> {
    fs::metadata("/proc/self").map(|m| m.uid()).map_err(IpcRootError::Uid)
}

/// The root directory server and clients use: `$PRFIT_IPC_ROOT`, else `/tmp/prfit-<uid>/`.
pub fn ipc_root(uid: u32) -> PathBuf {
    match std::env::var_os(IPC_ROOT_ENV) {
        Some(p) if !p.is_empty() => PathBuf::from(p),
        _ => PathBuf::from(format!("/tmp/prfit-{uid}")),
    }
}

/// Creates `path` with mode 0700 if it is missing, then checks that it is a real directory owned
/// by `uid` that no other user can write or enter.
pub fn ensure_private_dir(path: &Path, uid: u32) -> Result<(), IpcRootError> {
    let io_err = |source| IpcRootError::Io { path: path.to_owned(), source };
    match fs::DirBuilder::new().mode(0o700).create(path) {
        Ok(()) => {}
        Err(e) if e.kind() == io::ErrorKind::AlreadyExists => {}
        Err(e) => return Err(io_err(e)),
    }
    let meta = fs::symlink_metadata(path).map_err(io_err)?;
    let not_private = |reason: String| IpcRootError::NotPrivate { path: path.to_owned(), reason, uid };
    if meta.file_type().is_symlink() {
        return Err(not_private("it is a symbolic link".into()));
    }
    if !meta.is_dir() {
        return Err(not_private("it is not a directory".into()));
    }
    if meta.uid() != uid {
        return Err(not_private(format!("it is owned by uid {}", meta.uid())));
    }
    let mode = meta.permissions().mode() & 0o777;
    if mode & 0o077 != 0 {
        return Err(not_private(format!("its mode is {mode:04o}")));
    }
    Ok(())
}

/// The iceoryx2 configuration of every prfit node (server and clients): iceoryx2's defaults with
/// the private root directory and the per-user prefix (module docs). Creates the root if needed.
pub fn ipc_config() -> Result<Config, IpcRootError> {
    let uid = current_uid()?;
    let root = ipc_root(uid);
    ensure_private_dir(&root, uid)?;
    let mut text = root.to_string_lossy().into_owned();
    if !text.ends_with('/') {
        text.push('/');
    }
    let iox_root = IoxPath::new(text.as_bytes()).map_err(|_| IpcRootError::InvalidPath(root.clone()))?;
    let prefix = FileName::new(format!("prfit{uid}_").as_bytes())
        .map_err(|_| IpcRootError::InvalidPath(root.clone()))?;
    let mut config = Config::default();
    config.global.set_root_path(&iox_root);
    config.global.prefix = prefix;
    Ok(config)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scratch(name: &str) -> PathBuf {
        let p = std::env::temp_dir().join(format!("prfit-ipc-test-{}-{name}", std::process::id()));
        let _ = fs::remove_dir_all(&p);
        p
    }

    #[test]
    fn creates_a_private_directory_and_accepts_it_again() {
        let uid = current_uid().unwrap();
        let p = scratch("new");
        ensure_private_dir(&p, uid).unwrap();
        assert_eq!(fs::metadata(&p).unwrap().permissions().mode() & 0o777, 0o700);
        ensure_private_dir(&p, uid).unwrap();
        fs::remove_dir_all(&p).unwrap();
    }

    #[test]
    fn refuses_open_modes_foreign_owners_links_and_files() {
        let uid = current_uid().unwrap();
        let p = scratch("open");
        fs::create_dir(&p).unwrap();
        fs::set_permissions(&p, fs::Permissions::from_mode(0o777)).unwrap();
        let e = ensure_private_dir(&p, uid).unwrap_err().to_string();
        assert!(e.contains("mode is 0777"), "{e}");
        fs::set_permissions(&p, fs::Permissions::from_mode(0o700)).unwrap();
        let e = ensure_private_dir(&p, uid.wrapping_add(1)).unwrap_err().to_string();
        assert!(e.contains(&format!("owned by uid {uid}")), "{e}");

        let link = scratch("link");
        std::os::unix::fs::symlink(&p, &link).unwrap();
        let e = ensure_private_dir(&link, uid).unwrap_err().to_string();
        assert!(e.contains("symbolic link"), "{e}");
        let file = p.join("file");
        fs::write(&file, b"x").unwrap();
        let e = ensure_private_dir(&file, uid).unwrap_err().to_string();
        assert!(e.contains("not a directory"), "{e}");
        fs::remove_file(&link).unwrap();
        fs::remove_dir_all(&p).unwrap();
    }

    #[test]
    fn config_uses_the_private_root_and_user_prefix() {
        let c = ipc_config().unwrap();
        let uid = current_uid().unwrap();
        let root = c.global.root_path().to_string();
        assert!(root.ends_with('/'), "{root}");
        assert_eq!(c.global.prefix.to_string(), format!("prfit{uid}_"));
        assert!(fs::metadata(root.trim_end_matches('/')).unwrap().is_dir());
    }
}
