//! A service reply reaches a requester whose response reader is discovered only after its
//! request arrived.
//!
//! A client's request writer and response reader are separate DDS endpoints, discovered
//! separately; on a loaded machine the request can be taken before the server's response
//! writer has matched the reader. The response topic is volatile, so a reply written then is
//! lost for good and the client times out. Here the requester is plain RustDDS so the test
//! decides the order: it creates its response reader only once the server has taken the
//! request, and the reply must still arrive.
#![forbid(unsafe_code)]

use std::{
    sync::mpsc,
    thread,
    time::{Duration, Instant},
};

use msgs::{qos, RosService, Trigger, TriggerRequest, TriggerResponse};
use ros2_client::{Name, NodeName, NodeOptions, ServiceMapping};
use rustdds::{
    no_key::{DataReader, DataWriter},
    CDRDeserializerAdapter, CDRSerializerAdapter, TopicKind,
};

const WAIT: Duration = Duration::from_secs(15);

fn domain() -> u16 {
    std::env::var("ROS_DOMAIN_ID")
        .ok()
        .and_then(|d| d.parse().ok())
        .unwrap_or(100 + (std::process::id() % 100) as u16)
}

/// The requester: a request writer first, the response reader only after `taken` says the
/// server holds the request. Returns the reply it got, if any.
fn requester(service: String, taken: mpsc::Receiver<()>) -> Option<TriggerResponse> {
    let ctx = msgs::ros_context_for_domain(domain()).expect("context");
    let dp = ctx.domain_participant();
    let dds_qos = qos::to_dds(&qos::service());
    let request_topic = dp
        .create_topic(
            format!("rq/{service}Request"),
            "std_srvs::srv::dds_::Trigger_Request_".to_string(),
            &dds_qos,
            TopicKind::NoKey,
        )
        .expect("request topic");
    let response_topic = dp
        .create_topic(
            format!("rr/{service}Reply"),
            "std_srvs::srv::dds_::Trigger_Response_".to_string(),
            &dds_qos,
            TopicKind::NoKey,
        )
        .expect("response topic");
    let publisher = dp.create_publisher(&dds_qos).expect("publisher");
    let subscriber = dp.create_subscriber(&dds_qos).expect("subscriber");
    let writer: DataWriter<TriggerRequest, CDRSerializerAdapter<TriggerRequest>> = publisher
        .create_datawriter_no_key(&request_topic, None)
        .expect("request writer");
    assert!(
        writer.wait_for_matched_reader(|_| true, WAIT),
        "the server's request reader never matched"
    );
    writer
        .write(TriggerRequest::default(), None)
        .expect("request");
    taken
        .recv_timeout(WAIT)
        .expect("the server never took the request");
    let mut reader: DataReader<TriggerResponse, CDRDeserializerAdapter<TriggerResponse>> =
        subscriber
            .create_datareader_no_key(&response_topic, None)
            .expect("response reader");
    let deadline = Instant::now() + WAIT;
    while Instant::now() < deadline {
        if let Ok(Some(sample)) = reader.take_next_sample() {
            return Some(sample.into_value());
        }
        thread::sleep(Duration::from_millis(5));
    }
    None
}

#[test]
fn a_reply_reaches_a_response_reader_discovered_after_the_request() {
    let service = format!("reply_probe_{}", std::process::id());
    let ctx = msgs::ros_context_for_domain(domain()).expect("context");
    let mut node = ctx
        .new_node(
            NodeName::new("/", &service).expect("node name"),
            NodeOptions::new(),
        )
        .expect("node");
    let server = node
        .create_server::<TriggerRequest, TriggerResponse>(
            ServiceMapping::Enhanced,
            &Name::parse(&format!("/{service}")).expect("service name"),
            &Trigger::type_name(),
            qos::service(),
            qos::service(),
        )
        .expect("server");

    let (taken_tx, taken_rx) = mpsc::channel();
    let client = {
        let service = service.clone();
        thread::spawn(move || requester(service, taken_rx))
    };

    let deadline = Instant::now() + WAIT;
    let id = loop {
        if let Some((id, _request)) = server.receive_request().expect("request") {
            break id;
        }
        assert!(Instant::now() < deadline, "no request arrived");
        thread::sleep(Duration::from_millis(5));
    };
    // The requester's response reader does not exist yet: it is created now, while the
    // server replies.
    taken_tx.send(()).expect("requester alive");
    server
        .send_response(
            id,
            TriggerResponse {
                success: true,
                message: "answered".to_string(),
            },
        )
        .expect("reply");

    let reply = client.join().expect("requester thread");
    assert_eq!(
        reply,
        Some(TriggerResponse {
            success: true,
            message: "answered".to_string(),
        }),
        "the reply was written before the requester's response reader matched, and lost"
    );
}
