//! The six rcl_interfaces parameter services, and any other raw service of the node (its
//! std_srvs/Trigger ones), answering both request formats.
//!
//! ROS 2 RMWs disagree on where a request's id goes (`../shared/reference/ROS2_INTEROP.md`):
//! rmw_fastrtps puts it in the DDS sample identity and sends the bare request, rmw_cyclonedds
//! prefixes the payload with a 16-byte header `{u64 client guid; i64 sequence}` that the reply
//! must echo. ros2-client's own parameter services (and any server built with one
//! `ServiceMapping`) decode one format only, so a `ros2 param` from a machine on the other RMW
//! is never answered. ros2-client gives no hook between the DDS sample and its decoding, so the
//! servers here are ros2-client servers of [`RawPayload`], a message that is the payload's bytes
//! as they are (ServiceMapping::Enhanced hands the whole payload to it and puts the request's
//! sample identity on the reply, which is what Fast DDS clients match). The format is then told
//! from the bytes ([`decode`]): a request is bare if it decodes as the request type using every
//! byte, else Cyclone's if it does so after the 16-byte header. Every request type starts with a
//! sequence count, and read from a Cyclone header that count is 4 bytes of a GUID, far larger
//! than the payload, so the two cannot be confused. The reply is written in the request's format.
//!
//! These servers are created on the node, so `ros2 service list` and `ros2 node info` show them.

use serde::de::{DeserializeOwned, SeqAccess, Visitor};
use serde::ser::SerializeTuple;
use serde::{Deserialize, Deserializer, Serialize, Serializer};

use ros2_client::dds::rustdds::serialization::{
    deserialize_from_cdr_with_rep_id, to_writer_with_rep_id,
};
use ros2_client::dds::rustdds::RepresentationIdentifier;
use ros2_client::parameters::raw;
use ros2_client::rcl_interfaces as rcl;

use super::RosError;
use crate::config::params::{self as p, Range, Value};

/// A service payload as bytes, undecoded (see the module documentation).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RawPayload(pub Vec<u8>);

impl ros2_client::Message for RawPayload {}

impl Serialize for RawPayload {
    // A CDR tuple has no length prefix and a u8 no alignment: the bytes go out as they are.
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let mut t = s.serialize_tuple(self.0.len())?;
        for b in &self.0 {
            t.serialize_element(b)?;
        }
        t.end()
    }
}

impl<'de> Deserialize<'de> for RawPayload {
    // CDR is not self-describing: read bytes until the input ends. The deserializer reports the
    // end as an error, which here only means "that was all".
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct Bytes;
        impl<'de> Visitor<'de> for Bytes {
            type Value = RawPayload;
            fn expecting(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                f.write_str("a service payload")
            }
            fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<RawPayload, A::Error> {
                let mut v = Vec::new();
                while let Ok(Some(b)) = seq.next_element::<u8>() {
                    v.push(b);
                }
                Ok(RawPayload(v))
            }
        }
        d.deserialize_tuple(usize::MAX, Bytes)
    }
}

/// Where a request carried its id.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    /// Fast DDS: in the sample identity; the payload is the bare request.
    SampleIdentity,
    /// Cyclone DDS: this 16-byte header before the request, echoed in the reply.
    CycloneHeader([u8; 16]),
}

/// Decode `payload` as `T` if it uses every byte (up to 3 bytes of end padding).
fn exact<T: DeserializeOwned>(payload: &[u8]) -> Option<T> {
    let (v, used) =
        deserialize_from_cdr_with_rep_id::<T>(payload, RepresentationIdentifier::CDR_LE).ok()?;
    (used <= payload.len() && payload.len() - used < 4).then_some(v)
}

/// A parameter request that is neither a bare request nor one after a 16-byte header.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("a {len}-byte payload that is neither a bare request nor one after a 16-byte header")]
pub struct UndecodableRequest {
    /// The payload's length [bytes].
    pub len: usize,
}

/// A parameter value of a type no parameter here has.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum UnsupportedValue {
    /// NOT_SET: a request to delete the parameter.
    #[error("has no value (NOT_SET): deleting parameters is not supported")]
    NotSet,
    /// A byte, bool, integer or string array, or an unknown type.
    #[error("has the parameter type {0}, which no parameter here has (allowed: bool, integer, double, string, double array)")]
    Type(u8),
}

/// Tell the format of a request and decode it.
///
/// # Errors
/// [`UndecodableRequest`] if it is neither a bare request nor a Cyclone-headed one.
pub fn decode<T: DeserializeOwned>(payload: &[u8]) -> Result<(Format, T), UndecodableRequest> {
    if let Some(v) = exact::<T>(payload) {
        return Ok((Format::SampleIdentity, v));
    }
    if payload.len() >= 16 {
        if let Some(v) = exact::<T>(&payload[16..]) {
            let mut h = [0u8; 16];
            h.copy_from_slice(&payload[..16]);
            return Ok((Format::CycloneHeader(h), v));
        }
    }
    Err(UndecodableRequest { len: payload.len() })
}

/// A request that does not decode because a field is past its limit ([`super::bounded`]):
/// the format it was in (the one whose decode got that far), the body after any header, and
/// the reason, which names the field, its size and the limit. `None` for any other failure.
pub fn over_limit<T: DeserializeOwned>(payload: &[u8]) -> Option<(Format, &[u8], String)> {
    let mut candidates = vec![(Format::SampleIdentity, payload)];
    if payload.len() >= 16 {
        let mut h = [0u8; 16];
        h.copy_from_slice(&payload[..16]);
        candidates.push((Format::CycloneHeader(h), &payload[16..]));
    }
    candidates.into_iter().find_map(|(format, body)| {
        match deserialize_from_cdr_with_rep_id::<T>(body, RepresentationIdentifier::CDR_LE) {
            Err(e) if e.to_string().contains(super::bounded::PAST_LIMIT) => {
                Some((format, body, e.to_string()))
            }
            _ => None,
        }
    })
}

/// Encode a reply in `format`.
pub fn encode<T: Serialize>(format: Format, reply: &T) -> Vec<u8> {
    let mut out = match format {
        Format::SampleIdentity => Vec::new(),
        Format::CycloneHeader(h) => h.to_vec(),
    };
    // Writing into a Vec cannot fail; a reply type that cannot serialize is a bug here.
    let _ = to_writer_with_rep_id(&mut out, reply, RepresentationIdentifier::CDR_LE);
    out
}

/// The six services.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Service {
    /// list_parameters
    List,
    /// get_parameters
    Get,
    /// get_parameter_types
    GetTypes,
    /// describe_parameters
    Describe,
    /// set_parameters
    Set,
    /// set_parameters_atomically
    SetAtomically,
}

impl Service {
    /// All of them.
    pub const ALL: [Service; 6] = [
        Service::List,
        Service::Get,
        Service::GetTypes,
        Service::Describe,
        Service::Set,
        Service::SetAtomically,
    ];

    /// Service name under the node (`~/<name>`).
    pub fn name(self) -> &'static str {
        match self {
            Service::List => "list_parameters",
            Service::Get => "get_parameters",
            Service::GetTypes => "get_parameter_types",
            Service::Describe => "describe_parameters",
            Service::Set => "set_parameters",
            Service::SetAtomically => "set_parameters_atomically",
        }
    }

    /// rcl_interfaces service type.
    pub fn type_name(self) -> &'static str {
        match self {
            Service::List => "ListParameters",
            Service::Get => "GetParameters",
            Service::GetTypes => "GetParameterTypes",
            Service::Describe => "DescribeParameters",
            Service::Set => "SetParameters",
            Service::SetAtomically => "SetParametersAtomically",
        }
    }
}

/// rcl_interfaces/srv/SetParametersAtomically request (ros2-client has only the response).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct SetParametersAtomicallyRequest {
    /// The parameters, set together or not at all.
    pub parameters: Vec<raw::Parameter>,
}

/// A parameter value on the wire.
pub fn to_raw(v: &Value) -> raw::ParameterValue {
    let mut r = raw::ParameterValue {
        ptype: v.kind().ros_type(),
        boolean_value: false,
        int_value: 0,
        double_value: 0.0,
        string_value: String::new(),
        byte_array: Vec::new(),
        bool_array: Vec::new(),
        int_array: Vec::new(),
        double_array: Vec::new(),
        string_array: Vec::new(),
    };
    match v {
        Value::Bool(b) => r.boolean_value = *b,
        Value::Integer(i) => r.int_value = *i,
        Value::Double(d) => r.double_value = *d,
        Value::String(s) => r.string_value = s.clone(),
        Value::DoubleArray(a) => r.double_array = a.clone(),
    }
    r
}

/// The NOT_SET value (type 0), for names that are not parameters.
pub fn not_set() -> raw::ParameterValue {
    let mut r = to_raw(&Value::Bool(false));
    r.ptype = 0;
    r
}

/// A wire value as ours.
///
/// # Errors
/// [`UnsupportedValue`] for types no parameter here has (byte, bool, integer and string
/// arrays, NOT_SET).
pub fn from_raw(v: &raw::ParameterValue) -> Result<Value, UnsupportedValue> {
    Ok(match v.ptype {
        1 => Value::Bool(v.boolean_value),
        2 => Value::Integer(v.int_value),
        3 => Value::Double(v.double_value),
        4 => Value::String(v.string_value.clone()),
        8 => Value::DoubleArray(v.double_array.clone()),
        // An integer array for a double array (a YAML list of integers).
        7 => Value::DoubleArray(v.int_array.iter().map(|i| *i as f64).collect()),
        0 => return Err(UnsupportedValue::NotSet),
        t => return Err(UnsupportedValue::Type(t)),
    })
}

/// A descriptor on the wire.
pub fn descriptor(d: &p::Descriptor) -> raw::ParameterDescriptor {
    let (floating, integer) = match d.range {
        Some(Range::Double(a, b)) => (
            vec![raw::FloatingPointRange {
                from_value: a,
                to_value: b,
                step: 0.0,
            }],
            vec![],
        ),
        Some(Range::Integer(a, b)) => (
            vec![],
            vec![raw::IntegerRange {
                from_value: a,
                to_value: b,
                step: 1,
            }],
        ),
        None => (vec![], vec![]),
    };
    raw::ParameterDescriptor {
        name: d.name.clone(),
        r#type: d.kind.ros_type(),
        description: d.description.clone(),
        additional_constraints: d.constraints.clone(),
        read_only: d.read_only,
        dynamic_typing: false,
        floating_point_range: floating,
        integer_range: integer,
    }
}

/// The descriptor of a name that is not a parameter.
pub fn unknown_descriptor(name: &str) -> raw::ParameterDescriptor {
    raw::ParameterDescriptor {
        name: name.to_string(),
        r#type: 0,
        description: "not a parameter of this node".into(),
        additional_constraints: String::new(),
        read_only: true,
        dynamic_typing: false,
        floating_point_range: vec![],
        integer_range: vec![],
    }
}

/// A request, handled as far as the parameters allow.
#[derive(Debug)]
pub enum Handled {
    /// The reply to a read-only request (list, get, get types, describe).
    Reply(Vec<u8>),
    /// A set request, decoded, for the caller, which owns the configuration.
    Set {
        /// The request's format, for the reply.
        format: Format,
        /// Each parameter with its value, or why its value has no parameter type here.
        changes: Vec<(String, Result<Value, UnsupportedValue>)>,
        /// set_parameters_atomically: all or none.
        atomically: bool,
    },
}

/// Answer a read-only request from the parameters (`params` is called only for those); decode
/// a set request for the caller.
///
/// # Errors
/// [`UndecodableRequest`] for a payload in neither format (it cannot be answered).
pub fn handle(
    service: Service,
    payload: &[u8],
    params: impl FnOnce() -> Vec<p::Parameter>,
) -> Result<Handled, UndecodableRequest> {
    let set = |format, ps: &[raw::Parameter], atomically| Handled::Set {
        format,
        changes: changes(ps),
        atomically,
    };
    fn find<'a>(ps: &'a [p::Parameter], name: &str) -> Option<&'a p::Parameter> {
        ps.iter().find(|x| x.descriptor.name == name)
    }
    Ok(match service {
        Service::Set => {
            let (f, r): (_, rcl::SetParametersRequest) = decode(payload)?;
            set(f, &r.parameter, false)
        }
        Service::SetAtomically => {
            let (f, r): (_, SetParametersAtomicallyRequest) = decode(payload)?;
            set(f, &r.parameters, true)
        }
        Service::List => {
            let (f, r): (_, rcl::ListParametersRequest) = decode(payload)?;
            let params = params();
            let (names, prefixes) = p::list(
                params.iter().map(|x| x.descriptor.name.as_str()),
                &r.prefixes,
                r.depth,
            );
            Handled::Reply(encode(
                f,
                &rcl::ListParametersResponse {
                    result: rcl::ListParametersResult { names, prefixes },
                },
            ))
        }
        Service::Get => {
            let (f, r): (_, rcl::GetParametersRequest) = decode(payload)?;
            let params = params();
            let values = r
                .names
                .iter()
                .map(|n| find(&params, n).map_or_else(not_set, |x| to_raw(&x.value)))
                .collect();
            Handled::Reply(encode(f, &rcl::GetParametersResponse { values }))
        }
        Service::GetTypes => {
            let (f, r): (_, rcl::GetParameterTypesRequest) = decode(payload)?;
            let params = params();
            let values = r
                .names
                .iter()
                .map(|n| find(&params, n).map_or(0, |x| x.descriptor.kind.ros_type()))
                .collect();
            Handled::Reply(encode(f, &rcl::GetParameterTypesResponse { values }))
        }
        Service::Describe => {
            let (f, r): (_, rcl::DescribeParametersRequest) = decode(payload)?;
            let params = params();
            let values = r
                .names
                .iter()
                .map(|n| {
                    find(&params, n)
                        .map_or_else(|| unknown_descriptor(n), |x| descriptor(&x.descriptor))
                })
                .collect();
            Handled::Reply(encode(f, &rcl::DescribeParametersResponse { values }))
        }
    })
}

fn changes(ps: &[raw::Parameter]) -> Vec<(String, Result<Value, UnsupportedValue>)> {
    ps.iter()
        .map(|x| (x.name.clone(), from_raw(&x.value)))
        .collect()
}

/// Encode set results: one per parameter for set_parameters, one for the atomic set.
pub fn encode_set(
    format: Format,
    atomically: bool,
    results: Vec<raw::SetParametersResult>,
) -> Vec<u8> {
    if atomically {
        let result = results
            .into_iter()
            .next()
            .unwrap_or(raw::SetParametersResult {
                successful: true,
                reason: String::new(),
            });
        encode(format, &rcl::SetParametersAtomicallyResponse { result })
    } else {
        encode(format, &rcl::SetParametersResponse { results })
    }
}

/// A request handler: the service, the request payload → the reply payload (None: no reply).
pub type Handler = std::sync::Arc<dyn Fn(Service, &[u8]) -> Option<Vec<u8>> + Send + Sync>;

/// A handler of one raw service: the request payload → the reply payload (None: no reply).
pub type RawHandler = std::sync::Arc<dyn Fn(&[u8]) -> Option<Vec<u8>> + Send + Sync>;

/// Create the six services on `node` (`<node>/list_parameters`, …) and answer them on tokio
/// with `handler`.
///
/// # Errors
/// [`RosError::Create`] if a server cannot be created.
pub fn spawn_servers(node: &mut ros2_client::Node, handler: Handler) -> Result<(), RosError> {
    for service in Service::ALL {
        let handler = handler.clone();
        spawn_raw_server(
            node,
            service.name(),
            ("rcl_interfaces", service.type_name()),
            std::sync::Arc::new(move |payload: &[u8]| handler(service, payload)),
        )?;
    }
    Ok(())
}

/// Create the service `<node>/<name>` of type `(package, type)` as a server of raw payloads
/// (see the module documentation: both request formats), answered on tokio by `handler`, which
/// tells the format with [`decode`] and writes the reply with [`encode`].
///
/// # Errors
/// [`RosError::Create`] if the server cannot be created.
pub fn spawn_raw_server(
    node: &mut ros2_client::Node,
    name: &str,
    (package, type_name): (&str, &str),
    handler: RawHandler,
) -> Result<(), RosError> {
    // rmw's services default: reliable, volatile, keep last 10.
    let qos = ros2_client::QosProfile::publisher_default()
        .history(ros2_client::qos::History::KeepLast { depth: 10 });
    let fqn = node.fully_qualified_name();
    let full = ros2_client::Name::new(&fqn, name)
        .map_err(|e| RosError::create(format!("service {fqn}/{name}"), format!("{e:?}")))?;
    let server = node
        .create_server::<RawPayload, RawPayload>(
            ros2_client::ServiceMapping::Enhanced,
            &full,
            &ros2_client::ServiceTypeName::new(package, type_name),
            qos.clone(),
            qos,
        )
        .map_err(|e| RosError::create(format!("service {fqn}/{name}"), format!("{e:?}")))?;
    tokio::spawn(async move {
        loop {
            let Ok((id, request)) = server.async_receive_request().await else {
                continue;
            };
            if let Some(reply) = handler(&request.0) {
                let _ = server.async_send_response(id, RawPayload(reply)).await;
            }
        }
    });
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn both_request_formats_are_told_apart_and_answered_in_kind() {
        let req = rcl::GetParametersRequest {
            names: vec!["rate_hz".into(), "damping".into()],
        };
        let bare = encode(Format::SampleIdentity, &req);
        let header: [u8; 16] = [
            0x11, 0x22, 0x33, 0x44, 0x55, 0x66, 0x77, 0x88, 7, 0, 0, 0, 0, 0, 0, 0,
        ];
        let headed = encode(Format::CycloneHeader(header), &req);
        assert_eq!(headed.len(), bare.len() + 16);
        let (f, r): (_, rcl::GetParametersRequest) = decode(&bare).unwrap();
        assert_eq!((f, r.names.len()), (Format::SampleIdentity, 2));
        let (f, r): (_, rcl::GetParametersRequest) = decode(&headed).unwrap();
        assert_eq!(
            (f, r.names),
            (Format::CycloneHeader(header), req.names.clone())
        );
        // A header whose first word is a small count still decodes as Cyclone's: the bare
        // reading does not use every byte.
        let small: [u8; 16] = [0; 16];
        let headed = encode(Format::CycloneHeader(small), &req);
        let (f, _): (_, rcl::GetParametersRequest) = decode(&headed).unwrap();
        assert_eq!(f, Format::CycloneHeader(small));
        // Neither: refused with the reason.
        assert!(decode::<rcl::GetParametersRequest>(&[1, 2, 3]).is_err());
        // The raw payload type round-trips through the CDR serializer byte for byte.
        let raw_payload = RawPayload(headed.clone());
        let mut wire = Vec::new();
        to_writer_with_rep_id(&mut wire, &raw_payload, RepresentationIdentifier::CDR_LE).unwrap();
        assert_eq!(wire, headed);
        let (back, _) =
            deserialize_from_cdr_with_rep_id::<RawPayload>(&wire, RepresentationIdentifier::CDR_LE)
                .unwrap();
        assert_eq!(back, raw_payload);
    }
}
