//! DDS Security with the SROS2 conventions: which enclave a process uses, the checks made
//! before a secured participant is opened, and (feature `security`) the rustdds builtin
//! plugins (authentication PKI-DH, access control Permissions, crypto AES-GCM-GMAC).
//!
//! | variable | meaning (as rcl reads it) |
//! |---|---|
//! | `ROS_SECURITY_ENABLE` | `true` (exactly) turns security on; anything else: a plain participant |
//! | `ROS_SECURITY_STRATEGY` | `Enforce`: a missing enclave, or a binary built without the `security` feature, is an error. Anything else (rcl's default, `Permissive`): warn and run plain |
//! | `ROS_SECURITY_KEYSTORE` | the keystore root (`acrobot keystore init`) |
//! | `ROS_SECURITY_ENCLAVE_OVERRIDE` | the enclave path, e.g. `/lqr` (default `/`, rcl's); files in `<keystore>/enclaves/<path>/` |
//!
//! An enclave directory holds the files `rmw_dds_common` names: `identity_ca.cert.pem`,
//! `cert.pem`, `key.pem`, `permissions_ca.cert.pem`, `governance.p7s`, `permissions.p7s`.
//!
//! **Pre-flight** ([`preflight`]): rustdds 0.15.1 never looks at an X.509 certificate's validity
//! period (`src/security/certificate.rs` has no notBefore/notAfter check; `validate_local_identity`
//! in `src/security/authentication/authentication_builtin/authentication.rs` only checks the CA
//! signature), and its refusals of bad documents reach us as a bare
//! "not allowed by security" error. So before the participant is built, every file is checked
//! here with OpenSSL (the `openssl` crate): present, certificates inside their validity window,
//! `cert.pem` signed by the identity CA, both `.p7s` S/MIME signatures valid for the
//! permissions CA, the permissions' subject equal to the certificate's. Each failure is one
//! [`RosError::Security`] saying which file and why. `ACROBOT_SECURITY_SKIP_PREFLIGHT=1` skips
//! it (the tests use that to show what rustdds itself does).
//!
//! **Known limits of rustdds 0.15.1** (measured in `tests/tests/dds_security.rs`, sources cited):
//! * remote peers' certificate validity is not checked either (`begin_handshake_reply` /
//!   `process_handshake` in `authentication.rs` lines 536 and 726 only verify the CA signature):
//!   our nodes never start with an expired certificate, but would accept a foreign peer's;
//! * topic and type names still cross the wire in clear text: every user topic is published on
//!   the unprotected builtin `DCPSTopic` writer (`src/discovery/discovery.rs` line 1951, empty
//!   security attributes for `DCPS_TOPIC` in `access_control_builtin/local_entity_access_control.rs`),
//!   and the permissions document travels in the authentication handshake (as the spec says).
//!   Sample contents (joint names, states, torques) do not;
//! * payload protection (`data_protection_kind` ENCRYPT) does not decode: see [`crate::keystore`].
//!
//! Interop: the Cyclone DDS Python wheel (cyclonedds 11.0.1, `.venv-peers`) is built without DDS
//! Security: a `<Security>` element in `CYCLONEDDS_URI` gives "config: //CycloneDDS/Domain:
//! Security: unknown element" and the participant fails, and the wheel ships no
//! `libdds_security_{auth,ac,crypto}` plugins, so no Cyclone peer can read our secured topics.

#[cfg(feature = "security")]
use std::path::Path;
use std::path::PathBuf;

use crate::error::{Result, RosError};

/// `ROS_SECURITY_STRATEGY`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
pub enum Strategy {
    Enforce,
    Permissive,
}

/// The security part of the environment.
#[derive(Clone, Debug, PartialEq, Eq, serde::Serialize)]
pub struct SecurityEnv {
    pub enable: bool,
    pub strategy: Strategy,
    pub keystore: Option<PathBuf>,
    /// Enclave path (`/` by default).
    pub enclave: String,
    pub skip_preflight: bool,
}

/// The files of an enclave (rmw_dds_common's names).
pub const ENCLAVE_FILES: [&str; 6] =
    ["identity_ca.cert.pem", "cert.pem", "key.pem", "permissions_ca.cert.pem", "governance.p7s", "permissions.p7s"];

/// Whether this build has the rustdds security plugins.
pub const SECURITY_BUILT: bool = cfg!(feature = "security");

impl SecurityEnv {
    pub fn from_env() -> Self {
        Self::from_lookup(|k| std::env::var(k).ok())
    }

    pub fn from_lookup(get: impl Fn(&str) -> Option<String>) -> Self {
        let enable = get("ROS_SECURITY_ENABLE").as_deref() == Some("true");
        let strategy = if get("ROS_SECURITY_STRATEGY").as_deref() == Some("Enforce") {
            Strategy::Enforce
        } else {
            Strategy::Permissive
        };
        let keystore = get("ROS_SECURITY_KEYSTORE").filter(|s| !s.trim().is_empty()).map(PathBuf::from);
        let enclave =
            get("ROS_SECURITY_ENCLAVE_OVERRIDE").filter(|s| !s.trim().is_empty()).unwrap_or_else(|| "/".into());
        let skip_preflight = get("ACROBOT_SECURITY_SKIP_PREFLIGHT").as_deref() == Some("1");
        Self { enable, strategy, keystore, enclave, skip_preflight }
    }

    /// The enclave directory to secure the participant with; `None` = a plain participant
    /// (security off, or Permissive and something is missing: warned on stderr).
    pub fn resolve(&self) -> Result<Option<PathBuf>> {
        if !self.enable {
            return Ok(None);
        }
        let problem = |reason: String| -> Result<Option<PathBuf>> {
            match self.strategy {
                Strategy::Enforce => Err(RosError::security(
                    format!("enclave {}", self.enclave),
                    format!("{reason} (ROS_SECURITY_STRATEGY=Enforce)"),
                )),
                Strategy::Permissive => {
                    eprintln!("acrobot_ros: security: {reason}; ROS_SECURITY_STRATEGY is not Enforce, so running WITHOUT security");
                    Ok(None)
                }
            }
        };
        if !SECURITY_BUILT {
            return problem("this binary was built without the `security` feature (rustdds security plugins)".into());
        }
        let Some(ks) = &self.keystore else {
            return problem("ROS_SECURITY_ENABLE=true but ROS_SECURITY_KEYSTORE is not set".into());
        };
        if !self.enclave.starts_with('/') || self.enclave.split('/').any(|p| p == "..") {
            return Err(RosError::security(
                format!("enclave {}", self.enclave),
                "an enclave path is absolute (`/name`) and has no `..`",
            ));
        }
        let dir = ks.join("enclaves").join(self.enclave.trim_start_matches('/'));
        if !dir.is_dir() {
            return problem(format!("no enclave directory {}", dir.display()));
        }
        let missing: Vec<&str> = ENCLAVE_FILES.iter().copied().filter(|f| !dir.join(f).exists()).collect();
        if !missing.is_empty() {
            return problem(format!("enclave {} lacks {}", dir.display(), missing.join(", ")));
        }
        Ok(Some(dir))
    }
}

/// Add the builtin security plugins configured from enclave `dir` to `b` (after [`preflight`]).
#[cfg(feature = "security")]
pub fn secure_builder(
    b: rustdds::DomainParticipantBuilder,
    dir: &Path,
    skip_preflight: bool,
) -> Result<rustdds::DomainParticipantBuilder> {
    if !skip_preflight {
        preflight(dir)?;
    }
    let files = rustdds::DomainParticipantSecurityConfigFiles::with_ros_default_names(dir, String::new());
    Ok(b.builtin_security(files))
}

#[cfg(feature = "security")]
mod check {
    use super::*;
    use openssl::asn1::Asn1Time;
    use openssl::pkcs7::{Pkcs7, Pkcs7Flags};
    use openssl::stack::Stack;
    use openssl::x509::store::X509StoreBuilder;
    use openssl::x509::X509;

    fn read(dir: &Path, f: &str) -> Result<Vec<u8>> {
        let p = dir.join(f);
        std::fs::read(&p).map_err(|e| RosError::security(p.display().to_string(), format!("cannot read: {e}")))
    }

    pub(super) fn cert(dir: &Path, f: &str) -> Result<X509> {
        let p = dir.join(f);
        X509::from_pem(&read(dir, f)?)
            .map_err(|e| RosError::security(p.display().to_string(), format!("not a PEM X.509 certificate: {e}")))
    }

    pub(super) fn subject(c: &X509) -> String {
        c.subject_name()
            .entries()
            .map(|e| {
                format!("{}={}", e.object().nid().short_name().unwrap_or("?"), e.data().to_string().unwrap_or_default())
            })
            .collect::<Vec<_>>()
            .join(",")
    }

    /// A certificate inside its validity window now.
    pub(super) fn check_validity(path: &Path, c: &X509) -> Result<()> {
        let now = Asn1Time::days_from_now(0).map_err(|e| RosError::security("clock", e))?;
        let what = || format!("{} ({})", path.display(), subject(c));
        if c.not_before() > now {
            return Err(RosError::security(
                what(),
                format!("certificate is not valid yet: notBefore = {}, now = {}", c.not_before(), &*now),
            ));
        }
        if c.not_after() < now {
            return Err(RosError::security(
                what(),
                format!("certificate has expired: notAfter = {}, now = {}", c.not_after(), &*now),
            ));
        }
        Ok(())
    }

    /// The content of an S/MIME signed document whose signature verifies for `ca`.
    pub(super) fn verify_smime(dir: &Path, f: &str, ca: &X509) -> Result<String> {
        let p = dir.join(f);
        let bytes = read(dir, f)?;
        let (p7, content) = Pkcs7::from_smime(&bytes)
            .map_err(|e| RosError::security(p.display().to_string(), format!("not an S/MIME signed document: {e}")))?;
        let mut sb = X509StoreBuilder::new().map_err(|e| RosError::security("openssl", e))?;
        sb.add_cert(ca.clone()).map_err(|e| RosError::security("openssl", e))?;
        let store = sb.build();
        let certs = Stack::new().map_err(|e| RosError::security("openssl", e))?;
        let mut out = Vec::new();
        p7.verify(&certs, &store, content.as_deref(), Some(&mut out), Pkcs7Flags::TEXT).map_err(|e| {
            RosError::security(
                p.display().to_string(),
                format!("S/MIME signature does not verify against permissions_ca.cert.pem (tampered, or signed by another CA): {e}"),
            )
        })?;
        Ok(String::from_utf8_lossy(&out).into_owned())
    }
}

/// Check an enclave before rustdds sees it (see the module docs). Returns the certificate's subject.
#[cfg(feature = "security")]
pub fn preflight(dir: &Path) -> Result<String> {
    for f in ENCLAVE_FILES {
        if !dir.join(f).exists() {
            return Err(RosError::security(dir.display().to_string(), format!("missing {f}")));
        }
    }
    let id_ca = check::cert(dir, "identity_ca.cert.pem")?;
    check::check_validity(&dir.join("identity_ca.cert.pem"), &id_ca)?;
    let perm_ca = check::cert(dir, "permissions_ca.cert.pem")?;
    check::check_validity(&dir.join("permissions_ca.cert.pem"), &perm_ca)?;
    let cert = check::cert(dir, "cert.pem")?;
    check::check_validity(&dir.join("cert.pem"), &cert)?;
    let ca_key = id_ca.public_key().map_err(|e| RosError::security("identity_ca.cert.pem", e))?;
    if !cert.verify(&ca_key).unwrap_or(false) {
        return Err(RosError::security(
            dir.join("cert.pem").display().to_string(),
            "certificate is not signed by identity_ca.cert.pem",
        ));
    }
    let key = std::fs::read(dir.join("key.pem"))
        .map_err(|e| RosError::security(dir.join("key.pem").display().to_string(), e))?;
    let key = openssl::pkey::PKey::private_key_from_pem(&key).map_err(|e| {
        RosError::security(dir.join("key.pem").display().to_string(), format!("not a PEM private key: {e}"))
    })?;
    let pub_key = cert.public_key().map_err(|e| RosError::security("cert.pem", e))?;
    if !key.public_eq(&pub_key) {
        return Err(RosError::security(
            dir.join("key.pem").display().to_string(),
            "private key does not belong to cert.pem",
        ));
    }
    check::verify_smime(dir, "governance.p7s", &perm_ca)?;
    let permissions = check::verify_smime(dir, "permissions.p7s", &perm_ca)?;
    let subject = check::subject(&cert);
    let cn = cert
        .subject_name()
        .entries_by_nid(openssl::nid::Nid::COMMONNAME)
        .next()
        .and_then(|e| e.data().to_string().ok())
        .unwrap_or_default();
    if !permissions.contains(&format!("<subject_name>CN={cn}</subject_name>")) {
        return Err(RosError::security(
            dir.join("permissions.p7s").display().to_string(),
            format!("no grant for the certificate's subject {subject}"),
        ));
    }
    Ok(subject)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::HashMap;

    fn look(m: &[(&str, &str)]) -> impl Fn(&str) -> Option<String> {
        let m: HashMap<String, String> = m.iter().map(|(k, v)| (k.to_string(), v.to_string())).collect();
        move |k| m.get(k).cloned()
    }

    #[test]
    fn rcl_conventions() {
        let e = SecurityEnv::from_lookup(look(&[]));
        assert!(!e.enable);
        assert_eq!(e.strategy, Strategy::Permissive);
        assert_eq!(e.enclave, "/");
        assert_eq!(e.resolve().unwrap(), None);
        // "True" is not "true" (rcl compares exactly).
        assert!(!SecurityEnv::from_lookup(look(&[("ROS_SECURITY_ENABLE", "True")])).enable);
        let missing = [
            ("ROS_SECURITY_ENABLE", "true"),
            ("ROS_SECURITY_KEYSTORE", "/nonexistent/keystore"),
            ("ROS_SECURITY_ENCLAVE_OVERRIDE", "/lqr"),
        ];
        // Permissive: warned, plain.
        assert_eq!(SecurityEnv::from_lookup(look(&missing)).resolve().unwrap(), None);
        let mut enforce = missing.to_vec();
        enforce.push(("ROS_SECURITY_STRATEGY", "Enforce"));
        let err = SecurityEnv::from_lookup(look(&enforce)).resolve().unwrap_err().to_string();
        assert!(err.contains("Enforce"), "{err}");
        let bad = [
            ("ROS_SECURITY_ENABLE", "true"),
            ("ROS_SECURITY_KEYSTORE", "/tmp"),
            ("ROS_SECURITY_ENCLAVE_OVERRIDE", "/../x"),
            ("ROS_SECURITY_STRATEGY", "Enforce"),
        ];
        assert!(SecurityEnv::from_lookup(look(&bad)).resolve().is_err());
    }
}
