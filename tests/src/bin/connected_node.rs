//! Test fixture: a node with a publisher and a subscriber on one topic
//! (`pose_cmd` of `$HORTON_NS`), connected by one sample, so that iceoryx2
//! holds a zero-copy connection segment for the pair. Prints
//! `connected_node: connected` once the sample is through, then idles until
//! it is killed. A test SIGKILLs it to leave a dead node whose port owns
//! that segment.

use horton_bus::{Bus, Waiter, Wake};
use horton_msgs::PoseCommand;
use std::time::Duration;

fn main() {
    let ns = std::env::var("HORTON_NS").expect("HORTON_NS");
    let bus = Bus::join("connected-node", &ns).expect("bus");
    let publisher = bus.publisher::<PoseCommand>().expect("publisher");
    let subscriber = bus.subscriber::<PoseCommand>(1).expect("subscriber");
    publisher.send(PoseCommand::zero()).expect("send");
    let mut received = 0;
    while received == 0 {
        received = subscriber.drain(|_| ()).expect("receive");
    }
    println!("connected_node: connected");
    let waiter = Waiter::new().expect("waiter");
    while waiter.wait(Duration::from_secs(3600)).expect("wait") != Wake::Stop {}
}
