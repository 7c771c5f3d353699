//! The simulator's serial port: a pseudo-terminal whose slave the host opens through a
//! symbolic link, as it would open `/dev/ttyUSB0`.

use super::DeviceSimError;
use serialport::{SerialPort, TTYPort};
use std::io::{ErrorKind, Read, Write};
use std::path::{Path, PathBuf};
use std::time::Duration;

/// Bytes waiting unread on the host's side beyond which the simulator drops what it would
/// send: Linux's tty input buffer (`N_TTY_BUF_SIZE`) is 4096 bytes, so a real port whose
/// host does not read loses bytes at the same point, and a blocking write into a full pty
/// can never stall the simulator.
const MAX_UNREAD: u32 = 4096 - 256;

/// An open pty: the master the device talks through, and the slave kept open so that the
/// pty survives the host closing and reopening its end.
pub struct Pty {
    master: TTYPort,
    slave: TTYPort,
    path: PathBuf,
}

impl Pty {
    /// A new pty, raw. The slave we hold keeps neither TIOCEXCL nor a flock (do not call
    /// `set_exclusive(false)` on it: that takes a shared flock, and the host's exclusive
    /// open would then fail as "busy").
    pub fn open() -> Result<Self, DeviceSimError> {
        let (mut master, slave) = TTYPort::pair().map_err(DeviceSimError::Pty)?;
        // Zero timeouts: reads return what is there, writes never wait.
        master
            .set_timeout(Duration::ZERO)
            .map_err(DeviceSimError::Pty)?;
        let path = slave.name().map(PathBuf::from).ok_or_else(|| {
            DeviceSimError::Pty(serialport::Error::new(
                serialport::ErrorKind::Unknown,
                "the pty's slave has no name",
            ))
        })?;
        Ok(Pty {
            master,
            slave,
            path,
        })
    }

    /// The slave's path (`/dev/pts/N`).
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Everything the host has written so far.
    pub fn read_available(&mut self, into: &mut Vec<u8>) {
        let mut buffer = [0u8; 1024];
        loop {
            match self.master.read(&mut buffer) {
                Ok(0) => break,
                Ok(n) => into.extend_from_slice(&buffer[..n]),
                Err(e) if e.kind() == ErrorKind::Interrupted => continue,
                Err(_) => break,
            }
        }
    }

    /// Sends `bytes` if the host's side has room; `false` if they were dropped.
    pub fn write(&mut self, bytes: &[u8]) -> bool {
        if bytes.is_empty() {
            return true;
        }
        match self.slave.bytes_to_read() {
            Ok(unread) if unread <= MAX_UNREAD => self.master.write_all(bytes).is_ok(),
            _ => false,
        }
    }
}

/// Points the symbolic link `link` at `target`, replacing a symbolic link already there
/// (atomically, so a host never finds it missing); refuses to replace anything else.
pub fn point_link(link: &Path, target: &Path) -> Result<(), DeviceSimError> {
    let io = |source| DeviceSimError::Link {
        path: link.to_path_buf(),
        source,
    };
    match std::fs::symlink_metadata(link) {
        Ok(meta) if !meta.file_type().is_symlink() => {
            return Err(DeviceSimError::LinkOccupied(link.to_path_buf()))
        }
        Ok(_) => {}
        Err(e) if e.kind() == ErrorKind::NotFound => {}
        Err(e) => return Err(io(e)),
    }
    let mut temporary = link.as_os_str().to_owned();
    temporary.push(format!(".device-sim-{}", std::process::id()));
    let temporary = PathBuf::from(temporary);
    let _ = std::fs::remove_file(&temporary);
    std::os::unix::fs::symlink(target, &temporary).map_err(io)?;
    std::fs::rename(&temporary, link).map_err(|e| {
        let _ = std::fs::remove_file(&temporary);
        io(e)
    })
}

/// Removes `link` if it is a symbolic link to `target` (leaves anyone else's alone).
pub fn remove_link(link: &Path, target: &Path) {
    if std::fs::read_link(link).is_ok_and(|t| t == target) {
        let _ = std::fs::remove_file(link);
    }
}
