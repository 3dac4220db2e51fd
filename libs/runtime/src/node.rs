//! One iceoryx2 node per process, scoped to the run's domain, with start-up cleanup of the
//! resources of dead nodes.
//!
//! Domain isolation has two layers: every service name starts with `<domain>/`
//! ([`ServiceNames`]), and the iceoryx2 config prefix is `hdm.<domain>.`, so every file of the
//! run in `/dev/shm` and `/tmp/iceoryx2` carries the domain (and `.` cannot occur in a
//! domain, so no domain's prefix is a prefix of another's). Node listing and dead-node cleanup
//! use that config, so they see exactly the nodes of one domain.
//!
//! iceoryx2's node counter of a domain (its global management segment) outlives every node;
//! its removal is sound only when no other process uses the domain. The last process out
//! removes it, and *last* is proved, not guessed: every [`Runtime`] holds a shared lock on
//! the domain's lock file for its whole life, and the counter goes only under that lock
//! taken exclusively (see `domain_lock`), by the last process's drop or by
//! [`clean_domain`] once no process is left.

use crate::RuntimeError;
use crate::domain_lock::DomainLock;
use crate::ports::{InputKind, LocalTopic, Publisher, Subscriber};
use crate::tap::{AnyPublisher, AnyTap, TAP_BUFFER, Tap};
use handarm_msgs::{ServiceNames, Stamped};
use iceoryx2::prelude::*;
use std::fmt::Debug;
use std::path::PathBuf;

/// The iceoryx2 service flavour used everywhere: inter-process, single-threaded ports.
pub(crate) type Ipc = ipc::Service;

/// Buffer of every subscriber. Two is the minimum the lockstep "newest sample stamped before
/// t_k" rule needs (the producer may already have pushed its t_k sample on top of the t_(k-1)
/// one); four leaves room for scheduling noise in real-time mode. Safe overflow drops the
/// oldest, so the newest always wins and publishers never block.
pub const SUBSCRIBER_BUFFER: usize = 4;
/// Samples kept for late subscribers (a goal published once still reaches a late starter).
pub const HISTORY: usize = 1;
/// Publishers per service (`system/estop` and `sim/ack` have many writers).
pub const MAX_PUBLISHERS: usize = 24;
/// Subscribers per service (controllers, the launcher, recorders, tests).
pub const MAX_SUBSCRIBERS: usize = 16;
/// Nodes per service.
pub const MAX_NODES: usize = 40;

/// The iceoryx2 config prefix of `domain`: `hdm.<domain>.`.
pub fn shm_prefix(domain: &str) -> String {
    format!("hdm.{domain}.")
}

/// Every file of `domain` in `/dev/shm` and under `/tmp/iceoryx2` (iceoryx2's node and
/// service records, the lockstep board), sorted: what a run may leave behind, for the tests
/// that check it leaves nothing. Not for a cycle: it walks directories.
pub fn domain_files(domain: &str) -> Vec<String> {
    let prefix = shm_prefix(domain);
    let mut out = Vec::new();
    let mut stack = vec![PathBuf::from("/dev/shm"), PathBuf::from("/tmp/iceoryx2")];
    while let Some(dir) = stack.pop() {
        let Ok(rd) = std::fs::read_dir(&dir) else {
            continue;
        };
        for e in rd.flatten() {
            let p = e.path();
            if p.is_dir() {
                stack.push(p);
            } else if e.file_name().to_string_lossy().contains(&prefix) {
                out.push(p.display().to_string());
            }
        }
    }
    out.sort();
    out
}

/// How many dead nodes the start-up cleanup removed, and how many it could not.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Cleanup {
    /// Dead nodes whose resources were removed.
    pub removed: u64,
    /// Dead nodes that could not be removed (permissions, another cleaner).
    pub failed: u64,
}

/// A process's handle on its domain: the iceoryx2 node, the service names, and the factories
/// of typed ports. Cloning is cheap and shares the node (single-threaded).
#[derive(Clone)]
pub struct Runtime {
    inner: std::rc::Rc<Inner>,
}

struct Inner {
    names: ServiceNames,
    process: String,
    config: Config,
    node: std::mem::ManuallyDrop<Node<Ipc>>,
    cleanup: Cleanup,
    /// this process's share of the domain lock (taken before the node, left after it)
    lock: Option<DomainLock>,
    /// in-process delivery on ([`Runtime::deliver_in_process`])
    local: std::cell::Cell<bool>,
    /// the in-process side of each service with a port here, by service name
    topics: std::cell::RefCell<std::collections::HashMap<String, std::rc::Rc<dyn std::any::Any>>>,
}

impl Drop for Inner {
    /// Drops the node, then leaves the domain lock; if this process was the last in the
    /// domain, it also removes the domain's persistent node counter segment (`*.global_mgmt`
    /// in `/dev/shm`) and the lock file, so that a finished run leaves no file at all.
    fn drop(&mut self) {
        // the services of the in-process side go before the node
        self.topics.get_mut().clear();
        // SAFETY: `node` is not used after this point.
        unsafe { std::mem::ManuallyDrop::drop(&mut self.node) };
        if let Some(lock) = self.lock.take() {
            let config = &self.config;
            let domain = self.names.domain();
            lock.leave(|| {
                remove_counter_when_alone(config);
                wipe_when_alone(domain);
            });
        }
    }
}

/// Removes the domain's node counter segment if no node (alive or dead) is listed. Call only
/// while holding the domain lock exclusively: iceoryx2's removal requires that no other
/// process uses the domain, which the exclusive lock proves for every process of this crate
/// (see `domain_lock`); listing the nodes alone could not (a node may be in creation).
fn remove_counter_when_alone(config: &Config) -> bool {
    let mut others = false;
    let _ = Node::<Ipc>::list(config, |state| {
        tracing::debug!(node = ?state.node_id(), "node still in the domain");
        others = true;
        CallbackProgression::Stop
    });
    if others {
        return false;
    }
    // SAFETY: the caller holds the domain lock exclusively, so no other process of this
    // crate is in the domain or can join it until the lock is released, and no node of the
    // domain (alive or dead) is listed: the segment's contract, no other process using the
    // domain, holds.
    unsafe { iceoryx2::testing::remove_global_mgmt_segment::<Ipc>(config) }.unwrap_or(false)
}

/// Removes every file of `domain` that is still there (what a process killed while creating
/// its node leaves: a node record iceoryx2 lists as neither alive nor dead, so its dead-node
/// cleanup passes it by) and a killed launcher's lock file. Call only while holding the
/// domain lock exclusively: no process of this crate is in the domain then, so no file of it
/// is in use (the domain lock file itself goes after, in `clean_and_remove`).
fn wipe_when_alone(domain: &str) {
    crate::domain_lock::remove_stale_launcher_lock(domain);
    let keep = [
        crate::domain_lock::lock_path(domain),
        crate::domain_lock::launcher_lock_path(domain),
    ];
    for f in domain_files(domain) {
        let path = PathBuf::from(&f);
        if keep.contains(&path) {
            continue;
        }
        if std::fs::remove_file(&path).is_ok() {
            tracing::debug!(file = %f, "removed a file left in the domain");
            // the per-node folder under iceoryx2's node folder, once empty
            if let Some(dir) = path.parent()
                && dir.parent().is_some_and(|d| d.ends_with("nodes"))
            {
                let _ = std::fs::remove_dir(dir);
            }
        }
    }
}

/// Cleans a domain from outside (the launcher after a run, test harnesses): removes the
/// resources of its dead nodes and, if no process is left in the domain (the domain lock
/// taken exclusively), its node counter and lock file, so that nothing of the domain stays
/// in `/dev/shm`.
pub fn clean_domain(domain: &str) -> Result<Cleanup, RuntimeError> {
    let config = domain_config(domain)?;
    let cleanup = remove_dead_nodes(&config);
    if let Some(lock) = DomainLock::alone(domain)? {
        lock.clean_and_remove(|| {
            remove_counter_when_alone(&config);
            wipe_when_alone(domain);
        });
    }
    // the lockstep doorbell board of a killed plant-sim (not an iceoryx2 resource)
    crate::doorbell::remove_stale(domain);
    Ok(cleanup)
}

impl Debug for Runtime {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Runtime")
            .field("domain", &self.inner.names.domain())
            .field("process", &self.inner.process)
            .field("cleanup", &self.inner.cleanup)
            .finish()
    }
}

impl Runtime {
    /// Joins `domain` as `process`: removes what dead nodes of the domain left behind, then
    /// creates this process's node. Signals are left to [`StopFlag`](crate::StopFlag).
    ///
    /// The domain guard comes first: a domain run by a launcher that did not start this
    /// process is refused with [`RuntimeError::DomainInUse`] before anything is created
    /// ([`LauncherLock`](crate::LauncherLock)).
    pub fn new(domain: &str, process: &str) -> Result<Self, RuntimeError> {
        ServiceNames::new(domain)?;
        crate::domain_lock::check_launcher(domain)?;
        Self::guest(domain, process)
    }

    /// Joins `domain` as `process` without the domain guard: for an observer that joins a
    /// running system on purpose (a test's watcher or fault injector, a tool), never for a
    /// controller.
    pub fn guest(domain: &str, process: &str) -> Result<Self, RuntimeError> {
        let names = ServiceNames::new(domain)?;
        let config = domain_config(domain)?;
        let node_name = NodeName::new(process).map_err(|e| RuntimeError::Name {
            name: process.to_owned(),
            what: format!("{e:?}"),
        })?;
        let lock = DomainLock::join(domain)?;
        let cleanup = remove_dead_nodes(&config);
        if cleanup.removed + cleanup.failed > 0 {
            tracing::info!(
                domain,
                removed = cleanup.removed,
                failed = cleanup.failed,
                "removed resources of dead nodes"
            );
        }
        let node = match NodeBuilder::new()
            .name(&node_name)
            .config(&config)
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<Ipc>()
        {
            Ok(node) => node,
            Err(e) => {
                // leave as if the node had existed: the last one out cleans the domain
                lock.leave(|| {
                    remove_counter_when_alone(&config);
                });
                return Err(RuntimeError::Node {
                    node: process.to_owned(),
                    what: format!("{e:?}"),
                });
            }
        };
        Ok(Self {
            inner: std::rc::Rc::new(Inner {
                names,
                process: process.to_owned(),
                config,
                node: std::mem::ManuallyDrop::new(node),
                cleanup,
                lock: Some(lock),
                local: std::cell::Cell::new(false),
                topics: Default::default(),
            }),
        })
    }

    /// Turns on in-process delivery for the ports made from now on (on every clone of this
    /// runtime): a process that runs several nodes on one runtime ([`crate::fused`]) hands
    /// the samples of its own publishers straight to its own subscribers, and sends on
    /// iceoryx2 only what another process subscribes to (see [`Publisher`] and
    /// [`Subscriber`]: the samples and the pick rules are unchanged). Not for
    /// `system/estop`, which other processes raise.
    pub fn deliver_in_process(&self) {
        self.inner.local.set(true);
    }

    /// Whether in-process delivery is on ([`Runtime::deliver_in_process`]).
    pub fn delivers_in_process(&self) -> bool {
        self.inner.local.get()
    }

    /// The in-process side of `service`, when in-process delivery is on and covers the
    /// service; the service is opened the first time. `None` also for a payload type the
    /// service was opened with here before under another type: iceoryx2 then refuses it.
    fn local_topic<T>(
        &self,
        service: &str,
    ) -> Result<Option<std::rc::Rc<LocalTopic<T>>>, RuntimeError>
    where
        T: Debug + ZeroCopySend + Stamped + Copy + 'static,
    {
        if !self.inner.local.get() || service == self.inner.names.system_estop() {
            return Ok(None);
        }
        if let Some(any) = self.inner.topics.borrow().get(service) {
            return Ok(std::rc::Rc::clone(any).downcast::<LocalTopic<T>>().ok());
        }
        let topic = std::rc::Rc::new(LocalTopic::new(
            service.to_owned(),
            self.service::<T>(service)?,
        ));
        self.inner
            .topics
            .borrow_mut()
            .insert(service.to_owned(), topic.clone());
        Ok(Some(topic))
    }

    /// The service names of this domain.
    pub fn names(&self) -> &ServiceNames {
        &self.inner.names
    }

    /// The process name given at creation.
    pub fn process(&self) -> &str {
        &self.inner.process
    }

    /// What the start-up cleanup removed.
    pub fn cleanup(&self) -> Cleanup {
        self.inner.cleanup
    }

    /// The iceoryx2 config of the domain (prefix `hdm.<domain>.`).
    pub fn config(&self) -> &Config {
        &self.inner.config
    }

    /// The underlying iceoryx2 node (for what this API does not cover).
    pub fn node(&self) -> &Node<Ipc> {
        &self.inner.node
    }

    /// Removes the resources of dead nodes of the domain again (e.g. after a child died).
    pub fn cleanup_dead_nodes(&self) -> Cleanup {
        remove_dead_nodes(&self.inner.config)
    }

    fn service<T>(
        &self,
        service: &str,
    ) -> Result<
        iceoryx2::service::port_factory::publish_subscribe::PortFactory<Ipc, T, ()>,
        RuntimeError,
    >
    where
        T: Debug + ZeroCopySend + 'static,
    {
        let name = service_name(service)?;
        self.inner
            .node
            .service_builder(&name)
            .publish_subscribe::<T>()
            .enable_safe_overflow(true)
            // the deepest subscriber a service admits is a tap's; controllers ask for less
            .subscriber_max_buffer_size(TAP_BUFFER)
            .history_size(HISTORY)
            .subscriber_max_borrowed_samples(1)
            .max_publishers(MAX_PUBLISHERS)
            .max_subscribers(MAX_SUBSCRIBERS)
            .max_nodes(MAX_NODES)
            .open_or_create()
            .map_err(|e| RuntimeError::service(service, e))
    }

    /// A publisher on the full service name `service` (from [`Runtime::names`]).
    pub fn publisher<T>(&self, service: &str) -> Result<Publisher<T>, RuntimeError>
    where
        T: Debug + ZeroCopySend + Stamped + Copy + 'static,
    {
        if let Some(topic) = self.local_topic::<T>(service)? {
            return Ok(Publisher::on_topic(service.to_owned(), topic));
        }
        let inner = self
            .service::<T>(service)?
            .publisher_builder()
            .max_loaned_samples(1)
            .create()
            .map_err(|e| RuntimeError::port(service, "publisher", e))?;
        Ok(Publisher::new(service.to_owned(), inner))
    }

    /// A subscriber on the full service name `service`; `kind` decides which sample a
    /// lockstep cycle sees ([`InputKind`]).
    pub fn subscriber<T>(
        &self,
        service: &str,
        kind: InputKind,
    ) -> Result<Subscriber<T>, RuntimeError>
    where
        T: Debug + ZeroCopySend + Stamped + Copy + 'static,
    {
        if let Some(topic) = self.local_topic::<T>(service)? {
            return Ok(Subscriber::on_topic(service.to_owned(), topic, kind));
        }
        let inner = self
            .service::<T>(service)?
            .subscriber_builder()
            .buffer_size(SUBSCRIBER_BUFFER)
            .create()
            .map_err(|e| RuntimeError::port(service, "subscriber", e))?;
        Ok(Subscriber::new(service.to_owned(), inner, kind))
    }

    /// A [`Tap`] on the full service name `service`: every sample, in order, with lost
    /// samples counted (recorders, tools).
    pub fn tap<T>(&self, service: &str) -> Result<Tap<T>, RuntimeError>
    where
        T: Debug + ZeroCopySend + Stamped + Copy + 'static,
    {
        if let Some(topic) = self.local_topic::<T>(service)? {
            return Ok(Tap::on_topic(service.to_owned(), topic));
        }
        let inner = self
            .service::<T>(service)?
            .subscriber_builder()
            .buffer_size(TAP_BUFFER)
            .create()
            .map_err(|e| RuntimeError::port(service, "tap", e))?;
        Ok(Tap::new(service.to_owned(), inner))
    }

    /// A tap of the catalog payload type `t` on the full service name `service`, its type
    /// erased ([`AnyTap`]): for tools that pick their topics at run time.
    pub fn any_tap(
        &self,
        t: handarm_msgs::catalog::MsgType,
        service: &str,
    ) -> Result<Box<dyn AnyTap>, RuntimeError> {
        t.visit(crate::tap::OpenAnyTap { rt: self, service })
    }

    /// A publisher of the catalog payload type `t` on the full service name `service`, its
    /// type erased ([`AnyPublisher`]): for tools that pick their topics at run time.
    pub fn any_publisher(
        &self,
        t: handarm_msgs::catalog::MsgType,
        service: &str,
    ) -> Result<Box<dyn AnyPublisher>, RuntimeError> {
        t.visit(crate::tap::OpenAnyPublisher { rt: self, service })
    }

    /// How many publishers the full service name `service` has now, in every process of the
    /// domain (this one's included): a replay refuses to publish a topic someone else
    /// already does. In-process publishers of a runtime that delivers in process count only
    /// once their iceoryx2 port is open.
    pub fn publisher_count<T>(&self, service: &str) -> Result<usize, RuntimeError>
    where
        T: Debug + ZeroCopySend + 'static,
    {
        Ok(self
            .service::<T>(service)?
            .dynamic_config()
            .number_of_publishers())
    }

    /// A plain iceoryx2 subscriber that sees every sample (the lockstep master's acks).
    pub(crate) fn raw_subscriber<T>(
        &self,
        service: &str,
    ) -> Result<iceoryx2::port::subscriber::Subscriber<Ipc, T, ()>, RuntimeError>
    where
        T: Debug + ZeroCopySend + 'static,
    {
        self.service::<T>(service)?
            .subscriber_builder()
            .buffer_size(SUBSCRIBER_BUFFER)
            .create()
            .map_err(|e| RuntimeError::port(service, "subscriber", e))
    }
}

fn service_name(service: &str) -> Result<ServiceName, RuntimeError> {
    ServiceName::new(service).map_err(|e| RuntimeError::Name {
        name: service.to_owned(),
        what: format!("{e:?}"),
    })
}

/// The iceoryx2 config of a domain: defaults (no config file is read, so a stray
/// `iceoryx2.toml` cannot change a run), prefix `hdm.<domain>.`, dead-node cleanup when a
/// node is created.
pub fn domain_config(domain: &str) -> Result<Config, RuntimeError> {
    ServiceNames::new(domain)?;
    let mut config = Config::default();
    let prefix = shm_prefix(domain);
    config.global.prefix = FileName::new(prefix.as_bytes()).map_err(|e| RuntimeError::Name {
        name: prefix.clone(),
        what: format!("{e:?}"),
    })?;
    config.global.node.cleanup_dead_nodes_on_creation = true;
    config.global.node.cleanup_dead_nodes_on_destruction = true;
    config.global.service.cleanup_dead_nodes_on_open = true;
    Ok(config)
}

/// Lists the nodes of the domain of `config` and removes the resources of every dead one.
pub fn remove_dead_nodes(config: &Config) -> Cleanup {
    let mut dead = Vec::new();
    let listed = Node::<Ipc>::list(config, |state| {
        if let NodeState::Dead(view) = state {
            dead.push(view);
        }
        CallbackProgression::Continue
    });
    if let Err(e) = listed {
        tracing::warn!(error = ?e, "cannot list iceoryx2 nodes for cleanup");
    }
    let mut out = Cleanup::default();
    for view in dead {
        match view.blocking_remove_stale_resources(std::time::Duration::from_millis(500)) {
            Ok(()) => out.removed += 1,
            Err(e) => {
                tracing::warn!(error = ?e, "cannot remove the resources of a dead node");
                out.failed += 1;
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_last_process_out_removes_what_a_process_killed_in_node_creation_left() {
        let domain = format!("wipe-{}", std::process::id());
        // a node record without a live or dead node behind it, as a process killed while
        // creating its node leaves it, and a killed launcher's lock file
        let dir =
            PathBuf::from("/tmp/iceoryx2/nodes").join(format!("0000wipe{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let record = dir.join(format!("{}node.details", shm_prefix(&domain)));
        std::fs::write(&record, "half a record").unwrap();
        let launcher = crate::domain_lock::launcher_lock_path(&domain);
        std::fs::write(&launcher, "4194303\n").unwrap();
        let rt = Runtime::new(&domain, "later-run").unwrap();
        drop(rt);
        let left = domain_files(&domain);
        assert!(left.is_empty(), "left behind: {left:?}");
        assert!(!dir.exists(), "the empty node folder goes too");
    }
}
