//! Order-preserving work sharing over a few threads, each with its own state.

/// `f(state, item)` for every item, item k on `states[k mod n]` (n = the states that have work):
/// state 0 on the calling thread, the others on scoped threads. The results come back in item
/// order, so they are the same for any number of states. A panic in `f` is resumed here.
pub fn map_on_states<S: Send, T: Sync, R: Send>(
    states: &mut [S],
    items: &[T],
    f: impl Fn(&mut S, &T) -> R + Sync,
) -> Vec<R> {
    let n = states.len().min(items.len());
    if n <= 1 {
        return match states.first_mut() {
            Some(s) => items.iter().map(|it| f(s, it)).collect(),
            None => Vec::new(),
        };
    }
    let f = &f;
    let mut out: Vec<(usize, R)> = std::thread::scope(|scope| {
        let (first, rest) = states[..n].split_at_mut(1);
        let handles: Vec<_> = rest
            .iter_mut()
            .enumerate()
            .map(|(t, s)| {
                scope.spawn(move || {
                    items.iter().enumerate().skip(t + 1).step_by(n).map(|(k, it)| (k, f(s, it))).collect::<Vec<_>>()
                })
            })
            .collect();
        let mut mine: Vec<(usize, R)> =
            items.iter().enumerate().step_by(n).map(|(k, it)| (k, f(&mut first[0], it))).collect();
        for h in handles {
            mine.extend(h.join().unwrap_or_else(|p| std::panic::resume_unwind(p)));
        }
        mine
    });
    out.sort_by_key(|(k, _)| *k);
    out.into_iter().map(|(_, r)| r).collect()
}

/// `f(k)` for k in `0..count` on `workers` scoped threads, each taking the next k as it finishes
/// its last (for items of very different cost, such as the logs of an audit); a worker stops at
/// the end or when `f` breaks. A panic in `f` is resumed here.
pub fn pull(workers: usize, count: usize, f: impl Fn(usize) -> std::ops::ControlFlow<()> + Sync) {
    let next = std::sync::atomic::AtomicUsize::new(0);
    let (f, next) = (&f, &next);
    std::thread::scope(|scope| {
        for _ in 0..workers.clamp(1, count.max(1)) {
            scope.spawn(move || {
                loop {
                    let k = next.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
                    if k >= count || f(k).is_break() {
                        break;
                    }
                }
            });
        }
    });
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn results_come_back_in_item_order_with_each_state_used_for_its_share() {
        let items: Vec<u32> = (0..11).collect();
        for n in [1, 2, 3, 20] {
            let mut states: Vec<Vec<u32>> = vec![Vec::new(); n];
            let out = map_on_states(&mut states, &items, |seen, &x| {
                seen.push(x);
                x * x
            });
            assert_eq!(out, items.iter().map(|x| x * x).collect::<Vec<_>>(), "{n} states");
            let used = n.min(items.len());
            for (t, seen) in states.iter().enumerate() {
                let want: Vec<u32> =
                    if t < used { items.iter().copied().skip(t).step_by(used).collect() } else { Vec::new() };
                assert_eq!(*seen, want, "state {t} of {n}");
            }
        }
        assert!(map_on_states(&mut Vec::<()>::new(), &items, |_, x| *x).is_empty());
    }

    #[test]
    fn pull_visits_every_item_once_and_stops_on_break() {
        use std::ops::ControlFlow;
        use std::sync::Mutex;
        for workers in [1, 2, 5] {
            let seen = Mutex::new(Vec::new());
            pull(workers, 9, |k| {
                seen.lock().expect("lock").push(k);
                ControlFlow::Continue(())
            });
            let mut seen = seen.into_inner().expect("lock");
            seen.sort_unstable();
            assert_eq!(seen, (0..9).collect::<Vec<_>>(), "{workers} workers");
        }
        let calls = Mutex::new(0);
        pull(1, 9, |k| {
            *calls.lock().expect("lock") += 1;
            if k == 3 { ControlFlow::Break(()) } else { ControlFlow::Continue(()) }
        });
        assert_eq!(*calls.lock().expect("lock"), 4, "one worker stops at the break");
    }
}
