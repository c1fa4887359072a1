//! Raw serialized payloads, for the recorder (the bags issue).
//!
//! ros2-client's `Subscription<M>` always decodes. For recording we want the
//! bytes exactly as they came off the wire, so [`RawSubscription`] creates a
//! rustdds `SimpleDataReader` on the same participant with a
//! [`RawCdrAdapter`]: a `DeserializerAdapter` whose decoder copies the payload
//! instead of decoding it.
//!
//! What rustdds hands the adapter is the serialized payload *after* the 4-byte
//! encapsulation header, plus the header's representation identifier. The
//! ROS 2 / MCAP `cdr` message encoding stores the header too, so
//! [`RawCdr::bytes`] re-prepends it: `[rep_id_hi, rep_id_lo, 0, 0] ++ payload`.
//! The two option bytes are not passed through by rustdds; they are 0 for
//! every plain-CDR writer we know of (rustdds, Cyclone, Fast DDS), so the
//! result is byte-identical to the wire sample in practice.
//!
//! Usage (recorder):
//! ```ignore
//! let ctx = acrobot_ros::env::context(&DdsEnv::from_env()?)?;
//! let sub = RawSubscription::new(&ctx, "/joint_states", "sensor_msgs/msg/JointState", &acrobot_ros::qos::state_reader())?;
//! while let Some(sample) = sub.take()? { write(sample.bytes, sample.sequence_number, ...) }
//! // or async: sub.next().await
//! ```
//! The reader is not announced in `ros_discovery_info` (it does not belong to a
//! ros2-client `Node`), but it is an ordinary DDS reader that matches every
//! writer on the topic.

use std::convert::Infallible;

use futures::StreamExt;
use rustdds::no_key::{Decode, DefaultDecoder, DeserializerAdapter, SimpleDataReader};
use rustdds::{QosPolicies, RepresentationIdentifier, TopicKind};

use crate::error::{Result, RosError};
use crate::names;

/// One sample as received.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct RawCdr {
    /// Encapsulation header + payload, as the MCAP `cdr` encoding wants it.
    pub bytes: Vec<u8>,
}

/// One raw sample with its DDS metadata.
#[derive(Clone, Debug)]
pub struct RawSample {
    pub bytes: Vec<u8>,
    /// The writer's sequence number (1, 2, … per writer).
    pub sequence_number: i64,
    /// The writer's GUID, as 16 bytes.
    pub writer_guid: [u8; 16],
    /// Source timestamp (publish time) [ns since the Unix epoch], when the writer sent one.
    pub source_timestamp_ns: Option<i64>,
    /// When this process received it [ns since the Unix epoch].
    pub receive_timestamp_ns: i64,
}

fn rep_id_bytes(r: RepresentationIdentifier) -> [u8; 2] {
    const KNOWN: [(RepresentationIdentifier, [u8; 2]); 6] = [
        (RepresentationIdentifier::CDR_BE, [0, 0]),
        (RepresentationIdentifier::CDR_LE, [0, 1]),
        (RepresentationIdentifier::PL_CDR_BE, [0, 2]),
        (RepresentationIdentifier::PL_CDR_LE, [0, 3]),
        (RepresentationIdentifier::CDR2_BE, [0, 0x10]),
        (RepresentationIdentifier::CDR2_LE, [0, 0x11]),
    ];
    KNOWN.iter().find(|(k, _)| *k == r).map(|(_, b)| *b).unwrap_or([0, 1])
}

/// The decoder: copies instead of decoding.
#[derive(Clone, Copy, Debug, Default)]
pub struct RawDecoder;

impl<'de> Decode<'de, RawCdr> for RawDecoder {
    type Error = Infallible;
    fn decode_bytes(
        self,
        input: &'de [u8],
        encoding: RepresentationIdentifier,
    ) -> std::result::Result<RawCdr, Infallible> {
        let mut bytes = Vec::with_capacity(input.len() + 4);
        bytes.extend_from_slice(&rep_id_bytes(encoding));
        bytes.extend_from_slice(&[0, 0]);
        bytes.extend_from_slice(input);
        Ok(RawCdr { bytes })
    }
}

/// The adapter for `SimpleDataReader<RawCdr, RawCdrAdapter>`.
pub struct RawCdrAdapter;

impl DeserializerAdapter<RawCdr> for RawCdrAdapter {
    type Error = Infallible;
    type Decoded = RawCdr;
    fn supported_encodings() -> &'static [RepresentationIdentifier] {
        &[RepresentationIdentifier::CDR_LE, RepresentationIdentifier::CDR_BE]
    }
    fn transform_decoded(decoded: RawCdr) -> RawCdr {
        decoded
    }
}

impl DefaultDecoder<RawCdr> for RawCdrAdapter {
    type Decoder = RawDecoder;
    const DECODER: RawDecoder = RawDecoder;
}

/// A raw-payload subscription on a ROS topic.
pub struct RawSubscription {
    topic: String,
    reader: SimpleDataReader<RawCdr, RawCdrAdapter>,
    _subscriber: rustdds::Subscriber,
}

fn to_sample(
    topic: &str,
    r: rustdds::dds::result::ReadResult<rustdds::no_key::DeserializedCacheChange<RawCdr>>,
) -> Result<RawSample> {
    let dcc = r.map_err(|e| RosError::Read { topic: topic.to_string(), reason: e.to_string() })?;
    let mut guid = [0u8; 16];
    let g = dcc.writer_guid.to_bytes();
    guid.copy_from_slice(&g[..16]);
    let ts = ticks_to_ns;
    Ok(RawSample {
        sequence_number: i64::from(dcc.sequence_number),
        writer_guid: guid,
        source_timestamp_ns: dcc.source_timestamp().map(ts),
        receive_timestamp_ns: ts(dcc.receive_instant),
        bytes: dcc.into_value().bytes,
    })
}

/// An RTPS `Time_t` (seconds + 2^-32 fractions since the Unix epoch) in nanoseconds.
pub fn ticks_to_ns(t: rustdds::Timestamp) -> i64 {
    let ticks = t.to_ticks();
    let secs = (ticks >> 32) as i64;
    let frac = ticks & 0xffff_ffff;
    secs * 1_000_000_000 + ((frac * 1_000_000_000) >> 32) as i64
}

impl RawSubscription {
    /// Subscribe to `ros_topic` (e.g. `/joint_states`) of ROS type `ros_type`
    /// (e.g. `sensor_msgs/msg/JointState`) with the given reader QoS.
    pub fn new(
        ctx: &ros2_client::Context,
        ros_topic: &str,
        ros_type: &str,
        qos: &ros2_client::QosProfile,
    ) -> Result<Self> {
        let dp = ctx.domain_participant();
        let dds_qos: QosPolicies = qos.into();
        let dds_topic = names::dds_topic_name(ros_topic)?;
        let dds_type = names::dds_type_name(ros_type)?;
        let topic = dp
            .create_topic(dds_topic.clone(), dds_type, &dds_qos, TopicKind::NoKey)
            .map_err(|e| RosError::create(format!("raw topic {dds_topic}"), e))?;
        let subscriber = dp.create_subscriber(&dds_qos).map_err(|e| RosError::create("raw subscriber", e))?;
        let reader = subscriber
            .create_simple_datareader_no_key::<RawCdr, RawCdrAdapter>(&topic, Some(dds_qos))
            .map_err(|e| RosError::create(format!("raw reader {dds_topic}"), e))?;
        Ok(Self { topic: ros_topic.to_string(), reader, _subscriber: subscriber })
    }

    /// The ROS topic name.
    pub fn topic(&self) -> &str {
        &self.topic
    }

    /// Take one sample if one is waiting (non-blocking).
    pub fn take(&self) -> Result<Option<RawSample>> {
        self.reader.drain_read_notifications();
        match self.reader.try_take_one() {
            Ok(None) => Ok(None),
            r => to_sample(&self.topic, r.map(|o| o.expect("Some checked above"))).map(Some),
        }
    }

    /// Wait for the next sample (async; any executor).
    pub async fn next(&self) -> Result<RawSample> {
        let stream = self.reader.as_async_stream();
        futures::pin_mut!(stream);
        match stream.next().await {
            Some(r) => to_sample(&self.topic, r),
            None => Err(RosError::Read { topic: self.topic.clone(), reason: "reader stream ended".into() }),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn decoder_prepends_the_encapsulation_header() {
        let r = RawDecoder.decode_bytes(&[1, 2, 3], RepresentationIdentifier::CDR_LE).unwrap();
        assert_eq!(r.bytes, vec![0, 1, 0, 0, 1, 2, 3]);
        let r = RawDecoder.decode_bytes(&[], RepresentationIdentifier::CDR_BE).unwrap();
        assert_eq!(r.bytes, vec![0, 0, 0, 0]);
    }
}
