//! The twin over MQTT (`cellc twin --mqtt BROKER --prefix P`): it plays the cell's
//! controllers as `docs/BRIDGES.md` has them, clients of a broker. Each robot takes its
//! commands from `P/ROBOT/command` (a repeated id is ignored, as the contract asks of a
//! controller: a retained command comes again at every subscription) and publishes its
//! events on `P/ROBOT/event` at QoS 1, on a persistent session. The plant, its pacing
//! and its own safety check are the TCP twin's; what differs is that no executor
//! answers here: a command starts at the cell time of the wall clock when it arrives,
//! and the executor's cycle messages are not seen (compare its cycle count from
//! `query state` instead).

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{self, Receiver, RecvTimeoutError};
use std::time::{Duration, Instant};

use cell_runtime::control::executor::protocol::{Event, Outgoing};
use rumqttc::{Client, Packet, QoS};

use super::player::{Stop, Twin};
use crate::commands::bridge::link::Backoff;
use crate::commands::bridge::mqtt::{Broker, MqttTarget, refusal};

enum Note {
    Up,
    Down,
    /// The broker refused the twin for good (credentials, certificate).
    Refused(String),
    Command(String),
}

/// The broker's client and what it has confirmed.
struct Link {
    client: Client,
    rx: Receiver<Note>,
    prefix: String,
    /// QoS 1 publishes sent, and those the broker acknowledged.
    published: u64,
    acked: Arc<AtomicU64>,
}

impl Link {
    fn start(t: &MqttTarget, seed: u64) -> Result<Link, Stop> {
        let broker = Broker {
            url: t.broker.clone(),
            client_id: format!("cellc-twin-{}-{seed}", t.prefix.replace('/', "-")),
            ca_file: t.ca_file.clone(),
            user: t.user.clone(),
            will: None,
        };
        let mut o = broker.options().map_err(Stop::Unreachable)?;
        o.set_manual_acks(false);
        let (client, mut connection) = Broker::client(o);
        let (tx, rx) = mpsc::channel();
        let acked = Arc::new(AtomicU64::new(0));
        let (c, prefix, n) = (client.clone(), t.prefix.clone(), acked.clone());
        std::thread::spawn(move || {
            let mut backoff = Backoff::default();
            for e in connection.iter() {
                let note = match e {
                    Ok(rumqttc::Event::Incoming(Packet::ConnAck(_))) => {
                        backoff.reset();
                        let _ = c.try_subscribe(format!("{prefix}/+/command"), QoS::AtLeastOnce);
                        Note::Up
                    }
                    Ok(rumqttc::Event::Incoming(Packet::Publish(p))) => {
                        Note::Command(String::from_utf8_lossy(&p.payload).into_owned())
                    }
                    Ok(rumqttc::Event::Incoming(Packet::PubAck(_))) => {
                        n.fetch_add(1, Ordering::SeqCst);
                        continue;
                    }
                    Ok(_) => continue,
                    Err(e) => {
                        if let Some(why) = refusal(&e) {
                            let _ = tx.send(Note::Refused(why));
                            return;
                        }
                        let _ = tx.send(Note::Down);
                        std::thread::sleep(backoff.sleep_time());
                        continue;
                    }
                };
                if tx.send(note).is_err() {
                    return;
                }
            }
        });
        Ok(Link {
            client,
            rx,
            prefix: t.prefix.clone(),
            published: 0,
            acked,
        })
    }

    fn publish(&mut self, robot: &str, payload: String) {
        let topic = format!("{}/{robot}/event", self.prefix);
        if self
            .client
            .publish(topic, QoS::AtLeastOnce, false, payload.into_bytes())
            .is_ok()
        {
            self.published += 1;
        }
    }
}

impl Twin<'_> {
    fn wall_now(&self) -> f64 {
        self.t0 + self.wall0.elapsed().as_secs_f64() * self.o.speed
    }

    /// Publish `e` for `robot` (with the dialogue's faults: a malformed payload first,
    /// the event twice).
    fn publish_event(&mut self, link: &mut Link, robot: &str, e: &Event) {
        if self.plant.faults().malformed() {
            self.malformed += 1;
            link.publish(robot, "{\"type\":\"arrived\",\"robot\":".into());
        }
        link.publish(robot, e.to_line());
        self.events += 1;
        if self.plant.faults().dup() {
            self.duplicates += 1;
            link.publish(robot, e.to_line());
        }
        if let Some(ms) = self.plant.faults().delay_ms() {
            self.delayed += 1;
            std::thread::sleep(Duration::from_millis(ms));
        }
    }

    /// A command's payload arrived: start it at the wall clock's cell time (not
    /// before the plant's time, not after its next end of phase).
    fn mqtt_command(&mut self, link: &mut Link, payload: &str, next: f64) {
        let cmd = match serde_json::from_str::<Outgoing>(payload) {
            Ok(c @ Outgoing::Command { .. }) => c,
            _ => {
                self.violation(format!("a command that is not one: {payload}"));
                return;
            }
        };
        let t = self.wall_now().max(self.plant.now()).min(next);
        self.plant.set_now(t);
        if let Some(rej) = self.plant.message(&cmd) {
            if let Outgoing::Command { robot, .. } = &cmd {
                self.publish_event(link, robot, &rej);
            }
        }
    }

    /// Play the cell over MQTT until its cycles are done.
    pub(crate) fn run_mqtt(&mut self, target: &MqttTarget) -> Result<(), Stop> {
        let mut link = Link::start(target, self.o.seed)?;
        let until = Instant::now() + Duration::from_secs_f64(self.o.timeout_s);
        loop {
            match link
                .rx
                .recv_timeout(until.saturating_duration_since(Instant::now()))
            {
                Ok(Note::Up) => break,
                Ok(Note::Refused(why)) => {
                    return Err(Stop::Unreachable(format!(
                        "the broker {} refused the twin: {why}",
                        target.broker
                    )));
                }
                Ok(_) => {}
                Err(_) => {
                    return Err(Stop::Unreachable(format!(
                        "cannot reach the broker {} within {} s; start it first",
                        target.broker, self.o.timeout_s
                    )));
                }
            }
        }
        self.connected_once = true;
        self.plant.begin(0.0, 0);
        self.t0 = 0.0;
        self.wall0 = Instant::now();
        let mut last_progress = Instant::now();
        let mut down = false;
        loop {
            if self.plant.cycle_times().len() as u64 >= self.o.cycles {
                return self.finish(&link);
            }
            let next = self.plant.next_end();
            let deadline = if next.is_finite() {
                self.wall_at_time(next)
            } else {
                last_progress + Duration::from_secs_f64(self.o.timeout_s)
            };
            match link
                .rx
                .recv_timeout(deadline.saturating_duration_since(Instant::now()))
            {
                Ok(Note::Command(p)) => {
                    self.mqtt_command(&mut link, &p, next);
                    last_progress = Instant::now();
                }
                Ok(Note::Up) => {
                    if down {
                        self.reconnects += 1;
                        down = false;
                    }
                }
                Ok(Note::Down) => down = true,
                Ok(Note::Refused(why)) => {
                    return Err(Stop::Stalled(format!(
                        "the broker {} refused the twin: {why}",
                        target.broker
                    )));
                }
                Err(RecvTimeoutError::Disconnected) => {
                    return Err(Stop::Stalled("the broker's client stopped".into()));
                }
                Err(RecvTimeoutError::Timeout) if next.is_finite() => {
                    let events = self.plant.advance_to(next);
                    for e in events {
                        let robot = e.robot().unwrap_or_default().to_string();
                        self.publish_event(&mut link, &robot, &e);
                    }
                    last_progress = Instant::now();
                }
                Err(RecvTimeoutError::Timeout) => {
                    return Err(Stop::Stalled(format!(
                        "stalled: no robot is busy and no command came for {} s (cycle {} of {})",
                        self.o.timeout_s,
                        self.plant.cycle_times().len() + 1,
                        self.o.cycles
                    )));
                }
            }
        }
    }

    fn wall_at_time(&self, t: f64) -> Instant {
        self.wall0 + Duration::from_secs_f64(((t - self.t0) / self.o.speed).max(0.0))
    }

    /// The cycles are played: wait until the broker has every event, then leave.
    fn finish(&mut self, link: &Link) -> Result<(), Stop> {
        let until = Instant::now() + Duration::from_secs_f64(self.o.timeout_s);
        while link.acked.load(Ordering::SeqCst) < link.published && Instant::now() < until {
            std::thread::sleep(Duration::from_millis(10));
        }
        let _ = link.client.disconnect();
        std::thread::sleep(Duration::from_millis(50));
        if link.acked.load(Ordering::SeqCst) < link.published {
            return Err(Stop::Stalled(
                "the broker did not take every event in time".into(),
            ));
        }
        Ok(())
    }
}
