//! Waiting on the tick thread for the next command, or a deadline, with no
//! I/O reactor in between.
//!
//! The `/joint_command` stream is woken by RustDDS's event loop, which calls
//! the stream's waker when a sample lands in the reader's cache. Under
//! `smol::block_on` with a `smol::Timer` for the deadline, that wait would go
//! through async-io's reactor: inserting and removing the timer each tick
//! writes its `eventfd` twice and wakes the reactor's own thread, on every
//! tick, while the sample's wake-up itself needs none of it. Here the waker
//! unparks the tick thread directly ([`std::thread::Thread::unpark`], one
//! futex wake), and the deadline is the park's timeout.
//!
//! The waker is built once, on the thread that waits, and polling clones it
//! by reference count only: a wait allocates nothing.

use std::future::Future;
use std::pin::Pin;
use std::sync::Arc;
use std::task::{Context, Poll, Wake, Waker};
use std::thread::Thread;
use std::time::Instant;

/// Unparks the thread that built it.
struct Unpark(Thread);

impl Wake for Unpark {
    fn wake(self: Arc<Self>) {
        self.0.unpark();
    }

    fn wake_by_ref(self: &Arc<Self>) {
        self.0.unpark();
    }
}

/// Polls futures on the current thread, parking it between polls.
#[derive(Clone, Debug)]
pub(super) struct Parker {
    waker: Waker,
}

impl Parker {
    /// A parker for the calling thread: only that thread may call
    /// [`Parker::poll_until`] (another one would park itself and never be
    /// woken by the waker).
    pub(super) fn for_this_thread() -> Self {
        Self {
            waker: Waker::from(Arc::new(Unpark(std::thread::current()))),
        }
    }

    /// Poll `fut` until it is ready (`Some`) or `deadline` passes (`None`).
    /// A wake-up that finds the future still pending (a stale unpark, a
    /// spurious return of the park) only costs one more poll.
    pub(super) fn poll_until<F: Future + Unpin>(
        &self,
        fut: &mut F,
        deadline: Instant,
    ) -> Option<F::Output> {
        let mut cx = Context::from_waker(&self.waker);
        loop {
            if let Poll::Ready(out) = Pin::new(&mut *fut).poll(&mut cx) {
                return Some(out);
            }
            let now = Instant::now();
            if now >= deadline {
                return None;
            }
            std::thread::park_timeout(deadline - now);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::atomic::{AtomicBool, Ordering};
    use std::sync::Mutex;
    use std::time::Duration;

    /// Ready once `flag` is set; stores the waker it was polled with.
    struct Flagged {
        flag: Arc<AtomicBool>,
        waker: Arc<Mutex<Option<Waker>>>,
        polls: usize,
    }

    impl Future for Flagged {
        type Output = usize;
        fn poll(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<usize> {
            self.polls += 1;
            *self.waker.lock().unwrap() = Some(cx.waker().clone());
            if self.flag.load(Ordering::SeqCst) {
                Poll::Ready(self.polls)
            } else {
                Poll::Pending
            }
        }
    }

    fn flagged() -> (Flagged, Arc<AtomicBool>, Arc<Mutex<Option<Waker>>>) {
        let flag = Arc::new(AtomicBool::new(false));
        let waker = Arc::new(Mutex::new(None));
        let f = Flagged {
            flag: Arc::clone(&flag),
            waker: Arc::clone(&waker),
            polls: 0,
        };
        (f, flag, waker)
    }

    #[test]
    fn a_ready_future_is_returned_without_parking() {
        let p = Parker::for_this_thread();
        let (mut f, flag, _) = flagged();
        flag.store(true, Ordering::SeqCst);
        let far = Instant::now() + Duration::from_secs(60);
        assert_eq!(p.poll_until(&mut f, far), Some(1));
    }

    #[test]
    fn a_wake_from_another_thread_ends_the_park_long_before_the_deadline() {
        let p = Parker::for_this_thread();
        let (mut f, flag, waker) = flagged();
        let t = std::thread::spawn(move || {
            std::thread::sleep(Duration::from_millis(30));
            flag.store(true, Ordering::SeqCst);
            let w = waker
                .lock()
                .unwrap()
                .take()
                .expect("polled before the wake");
            w.wake();
        });
        let start = Instant::now();
        let got = p.poll_until(&mut f, start + Duration::from_secs(60));
        t.join().unwrap();
        assert!(got.is_some(), "the woken future was not returned");
        // Without the waker reaching this thread, the park would last the
        // whole 60 s.
        assert!(
            start.elapsed() < Duration::from_secs(30),
            "woken after {:?}",
            start.elapsed()
        );
    }

    #[test]
    fn a_pending_future_times_out_at_the_deadline_not_before() {
        let p = Parker::for_this_thread();
        let (mut f, _flag, _) = flagged();
        let start = Instant::now();
        let deadline = start + Duration::from_millis(40);
        assert_eq!(p.poll_until(&mut f, deadline), None);
        assert!(Instant::now() >= deadline);
    }

    #[test]
    fn a_stale_wake_costs_one_more_poll_and_the_wait_goes_on() {
        let p = Parker::for_this_thread();
        let (mut f, flag, waker) = flagged();
        // An unpark left over from before this wait.
        std::thread::current().unpark();
        let t = std::thread::spawn(move || {
            std::thread::sleep(Duration::from_millis(30));
            flag.store(true, Ordering::SeqCst);
            waker.lock().unwrap().take().expect("polled").wake();
        });
        let polls = p.poll_until(&mut f, Instant::now() + Duration::from_secs(60));
        t.join().unwrap();
        assert!(polls.is_some_and(|n| n >= 3), "polls: {polls:?}");
    }
}
