//! The hash map the schedulers key by state ([`Map`], with a fixed seed, so that runs
//! repeat) and [`DecisionCache`], decisions cached per exact state.

use crate::model::automaton::{Action, Automaton, State};

pub(crate) type Map<K, V> = hashbrown::HashMap<K, V, foldhash::fast::FixedState>;

pub(crate) fn new_map<K, V>() -> Map<K, V> {
    hashbrown::HashMap::with_hasher(foldhash::fast::FixedState::with_seed(0x9e37_79b9))
}

/// Decisions cached per exact state (packed key to action id), so that a scheduler
/// that decides online is a fixed policy over a run of many cycles and decides each
/// state once.
#[derive(Clone)]
pub(crate) struct DecisionCache {
    map: Map<Box<[u8]>, u32>,
}

impl DecisionCache {
    pub(crate) fn new() -> DecisionCache {
        DecisionCache { map: new_map() }
    }

    /// The cached decision for `state` as an index into `allowed`; on a miss, the key
    /// to [`DecisionCache::remember`] the decision under.
    pub(crate) fn lookup(
        &self,
        aut: &Automaton,
        state: &State,
        allowed: &[Action],
    ) -> Result<usize, Box<[u8]>> {
        let key = aut.key(state).into_boxed_slice();
        self.map
            .get(&key)
            .and_then(|&id| allowed.iter().position(|&a| aut.action_id(a) == Some(id)))
            .ok_or(key)
    }

    pub(crate) fn remember(&mut self, aut: &Automaton, key: Box<[u8]>, a: Action) {
        if let Some(id) = aut.action_id(a) {
            self.map.insert(key, id);
        }
    }
}
