//! An SROS2-layout keystore, made with OpenSSL through the `openssl` crate (the library the
//! `openssl` CLI is built on; no external tool is run): `acrobot keystore init DIR` and
//! `acrobot keystore enclave DIR NAME... --scenario S`.
//!
//! ```text
//! DIR/public/ca.cert.pem            the CA certificate (identity and permissions CA, as SROS2)
//! DIR/public/{identity,permissions}_ca.cert.pem -> ca.cert.pem
//! DIR/private/ca.key.pem            the CA key (0600); {identity,permissions}_ca.key.pem -> ca.key.pem
//! DIR/enclaves/governance.xml|.p7s  the domain governance, signed
//! DIR/enclaves/<name>/              cert.pem, key.pem (0600), permissions.xml|.p7s,
//!                                   governance.p7s, identity_ca.cert.pem, permissions_ca.cert.pem
//! ```
//! Keys are EC P-256 (SROS2's choice); the enclave certificate's subject is `CN=/<name>`.
//!
//! **Governance** (one rule for domains 0–232): no unauthenticated participants, join access
//! control on, discovery and liveliness `ENCRYPT`, RTPS `SIGN` (SROS2's default), and for every
//! topic (`*`): read and write access control, metadata `ENCRYPT`, data `NONE`. Metadata
//! protection wraps each whole DATA submessage, payload included, in AES-GCM (SEC_PREFIX /
//! SEC_BODY / SEC_POSTFIX): discovery and data are encrypted and authenticated.
//!
//! Why data `NONE` and not `ENCRYPT` (payload protection, which SROS2 also sets): rustdds 0.15.1
//! cannot decode its own encrypted payloads when their length is not a multiple of 4. The writer
//! pads the encoded payload to 4 bytes (`src/messages/submessages/data.rs` lines 206–208), the
//! reader keeps that padding as part of the payload (same file, lines 128–133: "the rest of the
//! submessage ... may contain some alignment padding"), and `decode_serialized_payload`
//! (`src/security/cryptographic/cryptographic_builtin/crypto_transform.rs` lines 787–789) cuts the
//! CryptoFooter off the *end* of that buffer, so the MAC it reads is shifted by the padding and
//! AES-GCM fails (`ring` "Unspecified", logged from `src/rtps/message_receiver.rs` line 721).
//! Measured: with data `ENCRYPT` the `std_msgs/Float64` and `ControllerStatus` samples from the
//! LQR never decode at the simulator (about 200 errors/s) and the lockstep run times out.
//!
//! **Permissions** (one grant per enclave, `default DENY`): the node's published and subscribed
//! topics from [`crate::launch::node_endpoints`] as DDS names (`/a/b` → `rt/a/b`), plus what
//! every ros2-client node needs: `ros_discovery_info` and `rt/parameter_events` (both ways),
//! `rt/rosout` (publish), `rt/clock` (subscribe: the spinner's `use_sim_time` reader), and its own parameter services (`rq/<name>/*` subscribe,
//! `rr/<name>/*` publish). The recorder subscribes `rt/*` and publishes only those node
//! internals. So in `hybrid_mpc_lqr` only `hybrid_switcher` may publish `rt/acrobot/effort` and
//! `rt/acrobot/status`; in `lqr_balance` only `lqr`.
//!
//! Signed documents are S/MIME `multipart/signed` with a `text/plain` part, as
//! `openssl smime -sign -text -signer ca.cert.pem -inkey ca.key.pem` (and SROS2) makes them:
//! `PKCS7_sign(DETACHED | TEXT)` + `SMIME_write_PKCS7`, SHA-256.

use std::path::{Path, PathBuf};

use openssl::asn1::Asn1Time;
use openssl::bn::{BigNum, MsbOption};
use openssl::ec::{EcGroup, EcKey};
use openssl::hash::MessageDigest;
use openssl::nid::Nid;
use openssl::pkcs7::{Pkcs7, Pkcs7Flags};
use openssl::pkey::{PKey, Private};
use openssl::stack::Stack;
use openssl::x509::extension::{BasicConstraints, KeyUsage};
use openssl::x509::{X509Builder, X509NameBuilder, X509};

use crate::error::{Result, RosError};
use crate::launch::NodeEndpoints;
use crate::names;

fn ossl(what: &str) -> impl Fn(openssl::error::ErrorStack) -> RosError + '_ {
    move |e| RosError::security(what.to_string(), e)
}

/// Validity of what is issued: from `from_days` (relative to now, may be negative) for `days`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Validity {
    pub from_days: i64,
    pub days: u32,
}

impl Default for Validity {
    fn default() -> Self {
        // A day of slack for clocks; ten years.
        Self { from_days: -1, days: 3650 }
    }
}

impl Validity {
    fn unix_range(&self) -> (i64, i64) {
        let now =
            std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_secs() as i64).unwrap_or(0);
        let a = now + self.from_days * 86_400;
        (a, a + self.days as i64 * 86_400)
    }
}

/// `YYYY-MM-DDThh:mm:ssZ` of a unix time (proleptic Gregorian, UTC).
pub fn xsd_datetime(t: i64) -> String {
    let days = t.div_euclid(86_400);
    let s = t.rem_euclid(86_400);
    // Howard Hinnant's civil_from_days.
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let y = yoe + era * 400;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = if m <= 2 { y + 1 } else { y };
    format!("{y:04}-{m:02}-{d:02}T{:02}:{:02}:{:02}Z", s / 3600, (s / 60) % 60, s % 60)
}

fn new_key() -> Result<PKey<Private>> {
    let group = EcGroup::from_curve_name(Nid::X9_62_PRIME256V1).map_err(ossl("EC group"))?;
    let ec = EcKey::generate(&group).map_err(ossl("EC key"))?;
    PKey::from_ec_key(ec).map_err(ossl("EC key"))
}

fn cert(
    subject_cn: &str,
    key: &PKey<Private>,
    issuer: Option<(&X509, &PKey<Private>)>,
    v: Validity,
    ca: bool,
) -> Result<X509> {
    let mut name = X509NameBuilder::new().map_err(ossl("name"))?;
    name.append_entry_by_nid(Nid::COMMONNAME, subject_cn).map_err(ossl("name"))?;
    let name = name.build();
    let mut b = X509Builder::new().map_err(ossl("x509"))?;
    b.set_version(2).map_err(ossl("x509"))?;
    let mut serial = BigNum::new().map_err(ossl("serial"))?;
    serial.rand(127, MsbOption::MAYBE_ZERO, false).map_err(ossl("serial"))?;
    let serial = serial.to_asn1_integer().map_err(ossl("serial"))?;
    b.set_serial_number(&serial).map_err(ossl("serial"))?;
    b.set_subject_name(&name).map_err(ossl("x509"))?;
    let (a, z) = v.unix_range();
    let (nb, na) =
        (Asn1Time::from_unix(a).map_err(ossl("notBefore"))?, Asn1Time::from_unix(z).map_err(ossl("notAfter"))?);
    b.set_not_before(&nb).map_err(ossl("notBefore"))?;
    b.set_not_after(&na).map_err(ossl("notAfter"))?;
    b.set_pubkey(key).map_err(ossl("x509"))?;
    if ca {
        b.append_extension(BasicConstraints::new().critical().ca().pathlen(1).build().map_err(ossl("ext"))?)
            .map_err(ossl("ext"))?;
    } else {
        b.append_extension(BasicConstraints::new().build().map_err(ossl("ext"))?).map_err(ossl("ext"))?;
        b.append_extension(KeyUsage::new().digital_signature().key_agreement().build().map_err(ossl("ext"))?)
            .map_err(ossl("ext"))?;
    }
    match issuer {
        None => {
            b.set_issuer_name(&name).map_err(ossl("x509"))?;
            b.sign(key, MessageDigest::sha256()).map_err(ossl("sign"))?;
        }
        Some((ic, ik)) => {
            b.set_issuer_name(ic.subject_name()).map_err(ossl("x509"))?;
            b.sign(ik, MessageDigest::sha256()).map_err(ossl("sign"))?;
        }
    }
    Ok(b.build())
}

/// S/MIME-sign `text` (as `openssl smime -sign -text`).
pub fn smime_sign(text: &str, ca: &X509, key: &PKey<Private>) -> Result<Vec<u8>> {
    let flags = Pkcs7Flags::DETACHED | Pkcs7Flags::TEXT;
    let certs = Stack::new().map_err(ossl("stack"))?;
    let p7 = Pkcs7::sign(ca, key, &certs, text.as_bytes(), flags).map_err(ossl("PKCS7_sign"))?;
    p7.to_smime(text.as_bytes(), flags).map_err(ossl("SMIME_write_PKCS7"))
}

fn write(path: &Path, bytes: &[u8], secret: bool) -> Result<()> {
    use std::io::Write;
    use std::os::unix::fs::OpenOptionsExt;
    let mut o = std::fs::OpenOptions::new();
    o.write(true).create(true).truncate(true);
    if secret {
        o.mode(0o600);
    }
    let mut f = o.open(path).map_err(|e| RosError::security(path.display().to_string(), e))?;
    f.write_all(bytes).map_err(|e| RosError::security(path.display().to_string(), e))
}

fn link(target: &str, at: &Path) -> Result<()> {
    let _ = std::fs::remove_file(at);
    std::os::unix::fs::symlink(target, at).map_err(|e| RosError::security(at.display().to_string(), e))
}

/// The governance document (see the module docs).
pub fn governance_xml() -> String {
    r#"<?xml version="1.0" encoding="UTF-8"?>
<dds xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://www.omg.org/spec/DDS-SECURITY/20170901/omg_shared_ca_governance.xsd">
  <domain_access_rules>
    <domain_rule>
      <domains>
        <id_range>
          <min>0</min>
          <max>232</max>
        </id_range>
      </domains>
      <allow_unauthenticated_participants>false</allow_unauthenticated_participants>
      <enable_join_access_control>true</enable_join_access_control>
      <discovery_protection_kind>ENCRYPT</discovery_protection_kind>
      <liveliness_protection_kind>ENCRYPT</liveliness_protection_kind>
      <rtps_protection_kind>SIGN</rtps_protection_kind>
      <topic_access_rules>
        <topic_rule>
          <topic_expression>*</topic_expression>
          <enable_discovery_protection>true</enable_discovery_protection>
          <enable_liveliness_protection>true</enable_liveliness_protection>
          <enable_read_access_control>true</enable_read_access_control>
          <enable_write_access_control>true</enable_write_access_control>
          <metadata_protection_kind>ENCRYPT</metadata_protection_kind>
          <data_protection_kind>NONE</data_protection_kind>
        </topic_rule>
      </topic_access_rules>
    </domain_rule>
  </domain_access_rules>
</dds>
"#
    .to_string()
}

/// The DDS topic names node `ep` may publish and subscribe (see the module docs).
pub fn dds_grants(ep: &NodeEndpoints) -> Result<(Vec<String>, Vec<String>)> {
    let mut publish = vec![
        "ros_discovery_info".to_string(),
        "rt/parameter_events".into(),
        "rt/rosout".into(),
        format!("rr/{}/*", ep.name),
    ];
    let mut subscribe = vec![
        "ros_discovery_info".to_string(),
        "rt/parameter_events".into(),
        "rt/clock".into(),
        format!("rq/{}/*", ep.name),
    ];
    for t in &ep.publish {
        publish.push(names::dds_topic_name(t)?);
    }
    if ep.subscribe_all {
        subscribe.push("rt/*".into());
    } else {
        for t in &ep.subscribe {
            subscribe.push(names::dds_topic_name(t)?);
        }
    }
    publish.dedup();
    subscribe.dedup();
    Ok((publish, subscribe))
}

/// The permissions document of enclave `/<name>`.
pub fn permissions_xml(name: &str, publish: &[String], subscribe: &[String], v: Validity) -> String {
    let (a, z) = v.unix_range();
    let topics = |ts: &[String]| ts.iter().map(|t| format!("            <topic>{t}</topic>\n")).collect::<String>();
    format!(
        r#"<?xml version="1.0" encoding="UTF-8"?>
<dds xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://www.omg.org/spec/DDS-SECURITY/20170901/omg_shared_ca_permissions.xsd">
  <permissions>
    <grant name="/{name}">
      <subject_name>CN=/{name}</subject_name>
      <validity>
        <not_before>{}</not_before>
        <not_after>{}</not_after>
      </validity>
      <allow_rule>
        <domains>
          <id_range>
            <min>0</min>
            <max>232</max>
          </id_range>
        </domains>
        <publish>
          <topics>
{}          </topics>
        </publish>
        <subscribe>
          <topics>
{}          </topics>
        </subscribe>
      </allow_rule>
      <default>DENY</default>
    </grant>
  </permissions>
</dds>
"#,
        xsd_datetime(a),
        xsd_datetime(z),
        topics(publish),
        topics(subscribe)
    )
}

fn load_ca(dir: &Path) -> Result<(X509, PKey<Private>)> {
    let cp = dir.join("public/ca.cert.pem");
    let kp = dir.join("private/ca.key.pem");
    let c = std::fs::read(&cp).map_err(|e| {
        RosError::security(
            cp.display().to_string(),
            format!("{e} (run `acrobot keystore init {}` first)", dir.display()),
        )
    })?;
    let k = std::fs::read(&kp).map_err(|e| RosError::security(kp.display().to_string(), e))?;
    Ok((X509::from_pem(&c).map_err(ossl("ca.cert.pem"))?, PKey::private_key_from_pem(&k).map_err(ossl("ca.key.pem"))?))
}

/// `acrobot keystore init DIR`: the CA, its links and the signed governance. Refuses to
/// overwrite an existing keystore's CA.
pub fn init(dir: &Path, v: Validity) -> Result<Vec<PathBuf>> {
    if dir.join("private/ca.key.pem").exists() {
        return Err(RosError::security(
            dir.display().to_string(),
            "a keystore is already there (private/ca.key.pem exists); not overwriting its CA",
        ));
    }
    for d in ["public", "private", "enclaves"] {
        std::fs::create_dir_all(dir.join(d))?;
    }
    std::fs::set_permissions(dir.join("private"), std::os::unix::fs::PermissionsExt::from_mode(0o700))?;
    let key = new_key()?;
    let ca = cert("acrobot_keystore_ca", &key, None, v, true)?;
    write(&dir.join("private/ca.key.pem"), &key.private_key_to_pem_pkcs8().map_err(ossl("key"))?, true)?;
    write(&dir.join("public/ca.cert.pem"), &ca.to_pem().map_err(ossl("cert"))?, false)?;
    for r in ["identity_ca", "permissions_ca"] {
        link("ca.cert.pem", &dir.join(format!("public/{r}.cert.pem")))?;
        link("ca.key.pem", &dir.join(format!("private/{r}.key.pem")))?;
    }
    let gov = governance_xml();
    write(&dir.join("enclaves/governance.xml"), gov.as_bytes(), false)?;
    write(&dir.join("enclaves/governance.p7s"), &smime_sign(&gov, &ca, &key)?, false)?;
    Ok(vec![dir.join("public/ca.cert.pem"), dir.join("private/ca.key.pem"), dir.join("enclaves/governance.p7s")])
}

/// `acrobot keystore enclave DIR NAME`: key, certificate `CN=/<name>` and signed permissions
/// for node `ep` (replaces an existing enclave of that name).
pub fn create_enclave(dir: &Path, ep: &NodeEndpoints, v: Validity) -> Result<PathBuf> {
    let (ca, ca_key) = load_ca(dir)?;
    let e = dir.join("enclaves").join(&ep.name);
    std::fs::create_dir_all(&e)?;
    let key = new_key()?;
    let c = cert(&format!("/{}", ep.name), &key, Some((&ca, &ca_key)), v, false)?;
    write(&e.join("key.pem"), &key.private_key_to_pem_pkcs8().map_err(ossl("key"))?, true)?;
    write(&e.join("cert.pem"), &c.to_pem().map_err(ossl("cert"))?, false)?;
    let (publish, subscribe) = dds_grants(ep)?;
    let xml = permissions_xml(&ep.name, &publish, &subscribe, v);
    write(&e.join("permissions.xml"), xml.as_bytes(), false)?;
    write(&e.join("permissions.p7s"), &smime_sign(&xml, &ca, &ca_key)?, false)?;
    link("../governance.p7s", &e.join("governance.p7s"))?;
    link("../../public/identity_ca.cert.pem", &e.join("identity_ca.cert.pem"))?;
    link("../../public/permissions_ca.cert.pem", &e.join("permissions_ca.cert.pem"))?;
    Ok(e)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dates() {
        assert_eq!(xsd_datetime(0), "1970-01-01T00:00:00Z");
        assert_eq!(xsd_datetime(951_782_400), "2000-02-29T00:00:00Z");
        assert_eq!(xsd_datetime(1_798_761_599), "2026-12-31T23:59:59Z");
    }

    #[test]
    fn keystore_round_trip_and_refusals() {
        let dir = std::env::temp_dir().join(format!("acrobot_keystore_unit_{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        init(&dir, Validity::default()).unwrap();
        assert!(init(&dir, Validity::default()).is_err(), "no second CA over the first");
        let ep = NodeEndpoints {
            name: "lqr".into(),
            kind: crate::nodes::NodeKind::Lqr,
            publish: vec!["/acrobot/effort".into()],
            subscribe: vec!["/joint_states".into()],
            subscribe_all: false,
        };
        let e = create_enclave(&dir, &ep, Validity::default()).unwrap();
        assert_eq!(crate::security::preflight(&e).unwrap(), "CN=/lqr");
        let xml = std::fs::read_to_string(e.join("permissions.xml")).unwrap();
        assert!(xml.contains("<topic>rt/acrobot/effort</topic>") && xml.contains("<topic>rt/joint_states</topic>"));
        use std::os::unix::fs::PermissionsExt;
        assert_eq!(std::fs::metadata(e.join("key.pem")).unwrap().permissions().mode() & 0o777, 0o600);
        // Expired and not-yet-valid certificates.
        let old = NodeEndpoints { name: "old".into(), ..ep.clone() };
        let e_old = create_enclave(&dir, &old, Validity { from_days: -30, days: 10 }).unwrap();
        let err = crate::security::preflight(&e_old).unwrap_err().to_string();
        assert!(err.contains("expired") && err.contains("CN=/old"), "{err}");
        let new = NodeEndpoints { name: "future".into(), ..ep.clone() };
        let e_new = create_enclave(&dir, &new, Validity { from_days: 5, days: 10 }).unwrap();
        let err = crate::security::preflight(&e_new).unwrap_err().to_string();
        assert!(err.contains("not valid yet"), "{err}");
        // A tampered permissions document.
        let p = e.join("permissions.p7s");
        let t = std::fs::read_to_string(&p).unwrap().replace("<topic>rt/joint_states</topic>", "<topic>rt/*</topic>");
        std::fs::write(&p, t).unwrap();
        let err = crate::security::preflight(&e).unwrap_err().to_string();
        assert!(err.contains("permissions.p7s") && err.contains("does not verify"), "{err}");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
