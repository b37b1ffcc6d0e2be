//! `~/pause`, `~/step` and `~/reset`: the service thread, and how the tick
//! loop serves the requests it forwards.

use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use anyhow::Context as _;
use futures::{future::Either, StreamExt};
use msgs::{qos, RosService, SetBool, Trigger, TriggerResponse};
use ros2_client::{Name, Node, ServiceMapping, Subscription};
use tracing::info;

use super::intake::CommandStream;
use super::Sim;
use crate::config::{Mode, ServiceNames};
use crate::timing::Grid;
use crate::wire::Command;

/// Send `what` to the tick loop and wait for its answer (at most 5 s).
async fn ask(ctl: &smol::channel::Sender<ControlRequest>, what: Control) -> (bool, String) {
    let (tx, rx) = smol::channel::bounded(1);
    if ctl.send(ControlRequest { what, reply: tx }).await.is_err() {
        return (false, "sim is shutting down".into());
    }
    let timeout = smol::Timer::after(Duration::from_secs(5));
    match futures::future::select(Box::pin(rx.recv()), timeout).await {
        Either::Left((Ok(r), _)) => r,
        Either::Left((Err(_), _)) => (false, "sim is shutting down".into()),
        Either::Right(_) => (false, "sim did not answer within 5 s".into()),
    }
}

/// Answer every request of `server`: `what` says what it asks of the tick loop, and `reply`
/// turns the loop's answer into the service's response.
async fn serve<Req, Resp>(
    server: &ros2_client::Server<Req, Resp>,
    ctl: &smol::channel::Sender<ControlRequest>,
    what: impl Fn(&Req) -> Control,
    reply: impl Fn(bool, String) -> Resp,
) where
    Req: ros2_client::Message + 'static,
    Resp: ros2_client::Message + 'static,
{
    let mut s = std::pin::pin!(server.receive_request_stream());
    while let Some(r) = s.next().await {
        if let Ok((id, req)) = r {
            let (success, message) = ask(ctl, what(&req)).await;
            let _ = server
                .async_send_response(id, reply(success, message))
                .await;
        }
    }
}

/// A request from a service to the tick loop.
pub(super) enum Control {
    Pause(bool),
    Step,
    Reset,
}

pub(super) struct ControlRequest {
    what: Control,
    reply: smol::channel::Sender<(bool, String)>,
}

/// What a service request asks the loop to do next.
enum After {
    Nothing,
    Resumed,
    Step(smol::channel::Sender<(bool, String)>),
    Reset,
}

/// `~/pause` (SetBool), `~/step` and `~/reset` (Trigger), served on a thread
/// of their own; each request is forwarded to the tick loop and answered with
/// what the loop did (or an error after 5 s, so a client never hangs).
pub(super) fn start_services(
    node: &mut Node,
    names: &ServiceNames,
    ctl: smol::channel::Sender<ControlRequest>,
) -> anyhow::Result<()> {
    let sname = |s: &str| Name::parse(s).with_context(|| format!("service {s}"));
    let pause = node
        .create_server::<<SetBool as RosService>::Request, <SetBool as RosService>::Response>(
            ServiceMapping::Enhanced,
            &sname(&names.pause)?,
            &SetBool::type_name(),
            qos::service(),
            qos::service(),
        )
        .context("pause service")?;
    let mut trigger = |name: &str, what: &str| {
        node.create_server::<<Trigger as RosService>::Request, TriggerResponse>(
            ServiceMapping::Enhanced,
            &sname(name)?,
            &Trigger::type_name(),
            qos::service(),
            qos::service(),
        )
        .with_context(|| format!("{what} service"))
    };
    let step = trigger(&names.step, "step")?;
    let reset = trigger(&names.reset, "reset")?;

    msgs::sched::spawn_helper("sim-services", move || {
        let pause_loop = serve(
            &pause,
            &ctl,
            |req| Control::Pause(req.data),
            |success, message| msgs::SetBoolResponse { success, message },
        );
        let trigger_reply = |success, message| TriggerResponse { success, message };
        let step_loop = serve(&step, &ctl, |_| Control::Step, trigger_reply);
        let reset_loop = serve(&reset, &ctl, |_| Control::Reset, trigger_reply);
        smol::block_on(futures::future::join3(pause_loop, step_loop, reset_loop));
    })
    .context("spawn services")?;
    Ok(())
}

impl Sim {
    fn handle_control(&mut self, req: ControlRequest, paused: &mut bool) -> After {
        match req.what {
            Control::Pause(p) => {
                let was = *paused;
                *paused = p;
                self.shared.snapshot(|s| s.paused = p);
                let _ = self.diag_events.try_send(());
                info!("{}", if p { "paused" } else { "resumed" });
                let _ = req.reply.try_send((
                    true,
                    format!(
                        "{} at t = {:.6} s",
                        if p { "paused" } else { "running" },
                        self.core.state().sim_time_s
                    ),
                ));
                if was && !p {
                    After::Resumed
                } else {
                    After::Nothing
                }
            }
            Control::Step if !*paused => {
                let _ = req.reply.try_send((
                    false,
                    "not paused: call ~/pause with data: true first".to_owned(),
                ));
                After::Nothing
            }
            Control::Step => After::Step(req.reply),
            Control::Reset => {
                self.core.reset();
                self.shared
                    .sim_time_bits
                    .store(0f64.to_bits(), Ordering::Relaxed);
                info!("reset to the initial state, t = 0");
                let _ = req
                    .reply
                    .try_send((true, "reset: t = 0.000000 s".to_owned()));
                After::Reset
            }
        }
    }

    /// Serve queued service requests; while paused, block here (waking every
    /// 100 ms for SIGINT). Returns false when the loop must stop.
    pub(super) fn serve_controls(
        &mut self,
        ctl: &smol::channel::Receiver<ControlRequest>,
        commands: &Subscription<Command>,
        stream: &mut impl CommandStream,
        paused: &mut bool,
        grid: &mut Option<(Grid, u64)>,
    ) -> bool {
        loop {
            let req = if *paused {
                let timer = smol::Timer::after(Duration::from_millis(100));
                match smol::block_on(futures::future::select(Box::pin(ctl.recv()), timer)) {
                    Either::Left((Ok(r), _)) => Some(r),
                    Either::Left((Err(_), _)) => return false,
                    Either::Right(_) => None,
                }
            } else {
                ctl.try_recv().ok()
            };
            if self.shared.shutdown.load(Ordering::Relaxed) {
                return false;
            }
            match req.map(|r| self.handle_control(r, paused)) {
                None if !*paused => return true,
                None | Some(After::Nothing) => {}
                Some(After::Resumed) | Some(After::Reset) => {
                    if let Some((g, k)) = grid.as_mut() {
                        g.reanchor(*k, Instant::now());
                    }
                }
                Some(After::Step(reply)) => {
                    let wait = match self.cfg.mode {
                        Mode::Realtime => self.cfg.command_deadline_s,
                        Mode::Lockstep => self.cfg.lockstep_timeout_s,
                    };
                    let retry = (self.cfg.mode == Mode::Lockstep)
                        .then(|| Duration::from_secs_f64(self.cfg.retry_interval_s));
                    let until = Instant::now() + Duration::from_secs_f64(wait);
                    // The tick publishes the state (and /clock) at this time,
                    // then steps physics one period further.
                    let published = self.core.state().sim_time_s;
                    self.one_tick(commands, stream, until, retry, Duration::ZERO);
                    let _ = reply.try_send((
                        true,
                        format!("stepped: t = {published:.6} s (state and /clock published)"),
                    ));
                }
            }
            if !*paused {
                return true;
            }
        }
    }
}
