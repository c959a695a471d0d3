//! Credentials of a run over Zenoh: one CA, and one certificate with its private key per
//! process (the plant's router and every agent), checked before a session opens.
//!
//! The names are the contract the router's access control matches (`cert_common_names`):
//! the plant's certificate has the common name `plant`, UAV K's `uav-K`. The router's
//! certificate also names the hosts the agents connect to (its subject alternative names),
//! because every client checks the name it dialled against it.
//!
//! A run generates its own set ([`generate`]) into `RUN_DIR/tls/`: the CA's private key is
//! never written, so once the run's processes hold their certificates nobody can issue
//! another one. A deployment brings its own set (`orchestrator certs` writes one in the same
//! layout, [`Layout`]), and each host needs only the CA certificate and its own pair.
//!
//! [`TlsFiles::check`] turns every mistake a user can make with these files into one line
//! naming the file: missing or unreadable, not PEM, a private key others can read, a
//! certificate expired or not yet valid, issued by another CA, for another process, or whose
//! key is not the one given.

use std::path::{Path, PathBuf};
use uav_contract::ids::UavId;

/// The CA certificate and one process's certificate and private key (PEM files).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct TlsFiles {
    /// The CA certificate every process trusts.
    pub ca: PathBuf,
    /// This process's certificate, issued by the CA.
    pub cert: PathBuf,
    /// This process's private key (owner-only).
    pub key: PathBuf,
}

/// Who a certificate is for: the common name the router's access control matches.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Role {
    /// The plant, the run's router.
    Plant,
    /// One UAV's agent.
    Uav(UavId),
}

impl Role {
    /// The certificate's common name: `plant` or `uav-K`.
    pub fn common_name(self) -> String {
        match self {
            Role::Plant => "plant".into(),
            Role::Uav(k) => format!("uav-{k}"),
        }
    }

    fn describe(self) -> String {
        match self {
            Role::Plant => "the plant's".into(),
            Role::Uav(k) => format!("UAV {k}'s"),
        }
    }
}

/// A credentials file that cannot be used; the message names the file and the problem.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{}: {problem}", file.display())]
pub struct CredentialError {
    /// The file at fault.
    pub file: PathBuf,
    /// What is wrong with it, and what to do.
    pub problem: String,
}

fn bad(file: &Path, problem: impl Into<String>) -> CredentialError {
    CredentialError { file: file.to_path_buf(), problem: problem.into() }
}

/// The file names of a credentials directory ([`generate`], `orchestrator certs`).
pub struct Layout;

impl Layout {
    /// The CA certificate: every host needs it.
    pub const CA: &'static str = "ca.pem";

    /// The certificate and key files of `role` in `dir`.
    pub fn files(dir: &Path, role: Role) -> TlsFiles {
        let name = role.common_name();
        TlsFiles { ca: dir.join(Self::CA), cert: dir.join(format!("{name}.pem")), key: dir.join(format!("{name}.key")) }
    }
}

/// Writes a fresh CA certificate and the certificates and keys of the plant and of UAVs
/// `1..=n` into `dir` (created owner-only; existing files are not overwritten). `hosts` are the
/// names or addresses the agents dial the router by (its subject alternative names); `days`
/// is how long the certificates are valid. The CA's private key is dropped, never written.
pub fn generate(dir: &Path, n: usize, hosts: &[String], days: u32) -> Result<(), CredentialError> {
    use rcgen::{BasicConstraints, CertificateParams, DnType, IsCa, Issuer, KeyPair, KeyUsagePurpose};
    let fail = |file: &Path, e: &dyn std::fmt::Display| bad(file, format!("cannot generate: {e}"));
    create_private_dir(dir)?;
    let now = time::OffsetDateTime::now_utc();
    let validity = |p: &mut CertificateParams| {
        // A minute back, so a host whose clock is a little behind accepts it at once.
        p.not_before = now - time::Duration::minutes(1);
        p.not_after = now + time::Duration::days(i64::from(days));
    };
    let ca_file = dir.join(Layout::CA);
    let ca_key = KeyPair::generate().map_err(|e| fail(&ca_file, &e))?;
    let mut ca = CertificateParams::default();
    ca.distinguished_name.push(DnType::CommonName, "uav-swarm run CA");
    ca.is_ca = IsCa::Ca(BasicConstraints::Constrained(0));
    ca.key_usages = vec![KeyUsagePurpose::KeyCertSign, KeyUsagePurpose::CrlSign];
    validity(&mut ca);
    let ca_cert = ca.self_signed(&ca_key).map_err(|e| fail(&ca_file, &e))?;
    write_new(&ca_file, ca_cert.pem().as_bytes(), 0o644)?;
    let issuer = Issuer::new(ca, ca_key);
    let roles = std::iter::once(Role::Plant).chain(UavId::all(n).map(Role::Uav));
    for role in roles {
        let files = Layout::files(dir, role);
        let names = if role == Role::Plant { hosts.to_vec() } else { Vec::new() };
        let mut p = CertificateParams::new(names).map_err(|e| fail(&files.cert, &e))?;
        p.distinguished_name.push(DnType::CommonName, role.common_name());
        validity(&mut p);
        let key = KeyPair::generate().map_err(|e| fail(&files.key, &e))?;
        let cert = p.signed_by(&key, &issuer).map_err(|e| fail(&files.cert, &e))?;
        write_new(&files.key, key.serialize_pem().as_bytes(), 0o600)?;
        write_new(&files.cert, cert.pem().as_bytes(), 0o644)?;
    }
    Ok(())
}

fn create_private_dir(dir: &Path) -> Result<(), CredentialError> {
    use std::os::unix::fs::DirBuilderExt;
    std::fs::DirBuilder::new()
        .recursive(true)
        .mode(0o700)
        .create(dir)
        .map_err(|e| bad(dir, format!("cannot create the credentials directory: {e}")))
}

/// Writes a file that must not exist yet, with `mode` from its creation on (a key is never
/// readable by others, not even for an instant).
fn write_new(file: &Path, bytes: &[u8], mode: u32) -> Result<(), CredentialError> {
    use std::io::Write;
    use std::os::unix::fs::OpenOptionsExt;
    let mut f = std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .mode(mode)
        .open(file)
        .map_err(|e| bad(file, format!("cannot create: {e}")))?;
    f.write_all(bytes).and_then(|()| f.sync_all()).map_err(|e| bad(file, format!("cannot write: {e}")))
}

fn read(file: &Path, what: &str) -> Result<Vec<u8>, CredentialError> {
    std::fs::read(file).map_err(|e| bad(file, format!("cannot read the {what}: {e}")))
}

/// The first certificate of a PEM file, as DER.
fn certificate_der(file: &Path, what: &str) -> Result<Vec<u8>, CredentialError> {
    let bytes = read(file, what)?;
    let (_, pem) = x509_parser::pem::parse_x509_pem(&bytes)
        .map_err(|e| bad(file, format!("the {what} is not a PEM certificate ({e})")))?;
    if pem.label != "CERTIFICATE" {
        return Err(bad(file, format!("the {what} holds a PEM \"{}\", not a CERTIFICATE", pem.label)));
    }
    Ok(pem.contents)
}

fn parse<'a>(
    file: &Path,
    der: &'a [u8],
    what: &str,
) -> Result<x509_parser::certificate::X509Certificate<'a>, CredentialError> {
    x509_parser::parse_x509_certificate(der)
        .map(|(_, c)| c)
        .map_err(|e| bad(file, format!("the {what} does not parse as X.509 ({e})")))
}

fn common_name(c: &x509_parser::certificate::X509Certificate<'_>) -> Option<String> {
    c.subject().iter_common_name().next().and_then(|n| n.as_str().ok()).map(str::to_string)
}

fn check_dates(
    file: &Path,
    c: &x509_parser::certificate::X509Certificate<'_>,
    what: &str,
) -> Result<(), CredentialError> {
    let v = c.validity();
    let now = x509_parser::time::ASN1Time::now();
    if now < v.not_before {
        return Err(bad(file, format!("the {what} is not valid before {} (check this host's clock)", v.not_before)));
    }
    if now > v.not_after {
        return Err(bad(file, format!("the {what} expired on {}", v.not_after)));
    }
    Ok(())
}

impl TlsFiles {
    /// Checks that these files are usable by `role`: the CA certificate is a CA's and valid;
    /// the certificate was issued by it, is valid now and names `role`; the private key is
    /// the owner's only and is the certificate's.
    pub fn check(&self, role: Role) -> Result<(), CredentialError> {
        let ca_der = certificate_der(&self.ca, "CA certificate")?;
        let ca = parse(&self.ca, &ca_der, "CA certificate")?;
        if !ca.is_ca() {
            return Err(bad(&self.ca, "this is not a CA certificate (give the CA that issued the run's certificates)"));
        }
        check_dates(&self.ca, &ca, "CA certificate")?;
        let der = certificate_der(&self.cert, "certificate")?;
        let cert = parse(&self.cert, &der, "certificate")?;
        check_dates(&self.cert, &cert, "certificate")?;
        if cert.verify_signature(Some(ca.public_key())).is_err() {
            return Err(bad(
                &self.cert,
                format!("not issued by the CA in {} (a certificate of another run or deployment?)", self.ca.display()),
            ));
        }
        let want = role.common_name();
        match common_name(&cert) {
            Some(cn) if cn == want => {}
            Some(cn) => {
                return Err(bad(
                    &self.cert,
                    format!("this certificate is for \"{cn}\", not {} (\"{want}\")", role.describe()),
                ))
            }
            None => {
                return Err(bad(&self.cert, format!("this certificate names no one: want the common name \"{want}\"")))
            }
        }
        self.check_key(&cert.public_key().subject_public_key.data)
    }

    fn check_key(&self, public: &[u8]) -> Result<(), CredentialError> {
        use std::os::unix::fs::PermissionsExt;
        let meta =
            std::fs::metadata(&self.key).map_err(|e| bad(&self.key, format!("cannot read the private key: {e}")))?;
        let mode = meta.permissions().mode() & 0o777;
        if mode & 0o077 != 0 {
            return Err(bad(
                &self.key,
                format!("the private key is readable by others (mode {mode:03o}): chmod 600 {}", self.key.display()),
            ));
        }
        let pem = read(&self.key, "private key")?;
        let pem = String::from_utf8(pem).map_err(|_| bad(&self.key, "the private key is not a PEM file"))?;
        let key =
            rcgen::KeyPair::from_pem(&pem).map_err(|e| bad(&self.key, format!("not a usable private key ({e})")))?;
        if key.public_key_raw() != public {
            return Err(bad(&self.key, format!("this key is not the key of {}", self.cert.display())));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scratch(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("uav-tls-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        d
    }

    fn uav(k: u64) -> Role {
        Role::Uav(UavId::new(k).expect("id"))
    }

    #[test]
    fn generated_credentials_check_for_their_own_process_only() {
        let d = scratch("own");
        generate(&d, 3, &["127.0.0.1".into()], 1).expect("generate");
        Layout::files(&d, Role::Plant).check(Role::Plant).expect("the plant's");
        Layout::files(&d, uav(2)).check(uav(2)).expect("UAV 2's");
        let e = Layout::files(&d, uav(2)).check(uav(3)).expect_err("UAV 2's pair is not UAV 3's");
        assert!(e.to_string().contains("is for \"uav-2\", not UAV 3's"), "{e}");
        let _ = std::fs::remove_dir_all(&d);
    }

    #[test]
    fn a_certificate_of_another_ca_is_named_as_such() {
        let (a, b) = (scratch("ca-a"), scratch("ca-b"));
        generate(&a, 1, &[], 1).expect("generate a");
        generate(&b, 1, &[], 1).expect("generate b");
        let mut f = Layout::files(&a, uav(1));
        f.ca = b.join(Layout::CA);
        let e = f.check(uav(1)).expect_err("foreign");
        assert!(e.to_string().contains("not issued by the CA in"), "{e}");
        assert_eq!(e.file, f.cert);
        // A leaf given as the CA is refused as not a CA.
        f.ca = f.cert.clone();
        let e = f.check(uav(1)).expect_err("not a CA");
        assert!(e.to_string().contains("not a CA certificate"), "{e}");
        for d in [a, b] {
            let _ = std::fs::remove_dir_all(&d);
        }
    }

    #[test]
    fn a_key_others_can_read_or_of_another_certificate_is_refused() {
        use std::os::unix::fs::PermissionsExt;
        let d = scratch("key");
        generate(&d, 2, &[], 1).expect("generate");
        let f = Layout::files(&d, uav(1));
        std::fs::set_permissions(&f.key, std::fs::Permissions::from_mode(0o644)).expect("chmod");
        let e = f.check(uav(1)).expect_err("world-readable key");
        assert!(e.to_string().contains("readable by others (mode 644)") && e.file == f.key, "{e}");
        std::fs::set_permissions(&f.key, std::fs::Permissions::from_mode(0o600)).expect("chmod");
        let mut g = f.clone();
        g.key = Layout::files(&d, uav(2)).key;
        let e = g.check(uav(1)).expect_err("another pair's key");
        assert!(e.to_string().contains("is not the key of"), "{e}");
        let _ = std::fs::remove_dir_all(&d);
    }

    #[test]
    fn missing_garbled_and_expired_files_are_named() {
        let d = scratch("bad");
        generate(&d, 1, &[], 1).expect("generate");
        let mut f = Layout::files(&d, uav(1));
        f.cert = d.join("nope.pem");
        let e = f.check(uav(1)).expect_err("missing");
        assert!(e.to_string().contains("nope.pem: cannot read the certificate"), "{e}");
        std::fs::write(d.join("garbage.pem"), b"hello").expect("write");
        f.cert = d.join("garbage.pem");
        let e = f.check(uav(1)).expect_err("garbage");
        assert!(e.to_string().contains("is not a PEM certificate"), "{e}");
        // A certificate whose validity ended yesterday.
        let old = scratch("old");
        generate_expired(&old);
        let e = Layout::files(&old, uav(1)).check(uav(1)).expect_err("expired");
        assert!(e.to_string().contains("expired on"), "{e}");
        for d in [d, old] {
            let _ = std::fs::remove_dir_all(&d);
        }
    }

    /// A set like [`generate`]'s whose UAV 1 certificate expired a day ago.
    fn generate_expired(dir: &Path) {
        use rcgen::{BasicConstraints, CertificateParams, DnType, IsCa, Issuer, KeyPair};
        create_private_dir(dir).expect("dir");
        let now = time::OffsetDateTime::now_utc();
        let ca_key = KeyPair::generate().expect("key");
        let mut ca = CertificateParams::default();
        ca.is_ca = IsCa::Ca(BasicConstraints::Unconstrained);
        let ca_cert = ca.self_signed(&ca_key).expect("ca");
        write_new(&dir.join(Layout::CA), ca_cert.pem().as_bytes(), 0o644).expect("write");
        let issuer = Issuer::new(ca, ca_key);
        let f = Layout::files(dir, uav(1));
        let mut p = CertificateParams::default();
        p.distinguished_name.push(DnType::CommonName, "uav-1");
        p.not_before = now - time::Duration::days(3);
        p.not_after = now - time::Duration::days(1);
        let key = KeyPair::generate().expect("key");
        let cert = p.signed_by(&key, &issuer).expect("sign");
        write_new(&f.key, key.serialize_pem().as_bytes(), 0o600).expect("write");
        write_new(&f.cert, cert.pem().as_bytes(), 0o644).expect("write");
    }
}
