//! The two unstable sorts graspnetAPI's results depend on, reproduced exactly, so that tied scores
//! come out in the official order and not in an order of our choosing.
//!
//! - [`numpy_argsort`]: `np.argsort(a)` of numpy 1.23 (graspnetAPI pins it), the default `quicksort`
//!   kind: an introsort (median-of-three quicksort, insertion sort below 17 elements, heapsort past
//!   a depth of 2·⌊log2 n⌋). graspnetAPI ranks each object's grasps with it (`sort_by_score`) and a
//!   frame's evaluated grasps (`np.argsort(-confidence)` in `eval_scene`).
//! - [`grasp_nms_order`]: the order `grasp_nms` 1.0.2 visits grasps in: libstdc++'s `std::sort` of
//!   `(index, score)` pairs with `a.score > b.score` (introsort with a threshold of 16, median of
//!   three moved to the front, an unguarded partition, heapsort past 2·⌊log2 n⌋, a final insertion
//!   sort).
//!
//! No crate offers either: they are specific algorithms whose tie order is the point. Both are
//! checked against the real numpy and a compiled `grasp_nms` on vectors with many ties
//! (`tests/reference_sort.rs`) and by the differential harness (`scripts/reference/differential.py`).

/// numpy's `less` for doubles: NaNs sort last.
fn np_less(a: f64, b: f64) -> bool {
    a < b || (b.is_nan() && !a.is_nan())
}

/// Partitions of more than this many elements (`pr - pl`) are quicksorted (numpy `SMALL_QUICKSORT`).
const NUMPY_SMALL_QUICKSORT: usize = 15;

/// `np.argsort(keys)` (kind `quicksort`) of numpy 1.23: indices that sort `keys` ascending.
pub fn numpy_argsort(keys: &[f64]) -> Vec<usize> {
    let v = keys;
    let mut t: Vec<usize> = (0..keys.len()).collect();
    let n = t.len();
    if n < 2 {
        return t;
    }
    let less = |a: usize, b: usize| np_less(v[a], v[b]);
    let mut stack: Vec<(usize, usize, i64)> = Vec::new();
    let (mut pl, mut pr) = (0usize, n - 1);
    let mut cdepth = 2 * i64::from(usize::BITS - 1 - n.leading_zeros());
    loop {
        // As in numpy, the depth is only checked when a partition is taken up.
        if cdepth < 0 {
            numpy_aheapsort(v, &mut t[pl..=pr]);
        } else {
            while pr - pl > NUMPY_SMALL_QUICKSORT {
                let pm = pl + ((pr - pl) >> 1);
                if less(t[pm], t[pl]) {
                    t.swap(pm, pl);
                }
                if less(t[pr], t[pm]) {
                    t.swap(pr, pm);
                }
                if less(t[pm], t[pl]) {
                    t.swap(pm, pl);
                }
                let vp = v[t[pm]];
                let mut pi = pl;
                let mut pj = pr - 1;
                t.swap(pm, pj);
                loop {
                    pi += 1;
                    while np_less(v[t[pi]], vp) {
                        pi += 1;
                    }
                    pj -= 1;
                    while np_less(vp, v[t[pj]]) {
                        pj -= 1;
                    }
                    if pi >= pj {
                        break;
                    }
                    t.swap(pi, pj);
                }
                t.swap(pi, pr - 1);
                cdepth -= 1;
                // Push the larger partition, go on with the smaller.
                if pi - pl < pr - pi {
                    stack.push((pi + 1, pr, cdepth));
                    pr = pi - 1;
                } else {
                    stack.push((pl, pi - 1, cdepth));
                    pl = pi + 1;
                }
            }
            for pi in pl + 1..=pr {
                let vi = t[pi];
                let vp = v[vi];
                let mut pj = pi;
                while pj > pl && np_less(vp, v[t[pj - 1]]) {
                    t[pj] = t[pj - 1];
                    pj -= 1;
                }
                t[pj] = vi;
            }
        }
        match stack.pop() {
            Some((l, r, d)) => {
                pl = l;
                pr = r;
                cdepth = d;
            }
            None => break,
        }
    }
    t
}

/// numpy's `aheapsort_` on one partition (1-based heap indexing as in its source: a[k] is t[k - 1]).
fn numpy_aheapsort(v: &[f64], t: &mut [usize]) {
    let mut n = t.len();
    let mut l = n >> 1;
    while l > 0 {
        let tmp = t[l - 1];
        numpy_sift_down(v, t, tmp, l, n);
        l -= 1;
    }
    while n > 1 {
        let tmp = t[n - 1];
        t[n - 1] = t[0];
        n -= 1;
        numpy_sift_down(v, t, tmp, 1, n);
    }
}

/// The inner loop of `aheapsort_`: `tmp` sinks from heap position `i` within the first `n`.
fn numpy_sift_down(v: &[f64], t: &mut [usize], tmp: usize, mut i: usize, n: usize) {
    let less = |a: usize, b: usize| np_less(v[a], v[b]);
    let mut j = i << 1;
    while j <= n {
        if j < n && less(t[j - 1], t[j]) {
            j += 1;
        }
        if less(tmp, t[j - 1]) {
            t[i - 1] = t[j - 1];
            i = j;
            j += j;
        } else {
            break;
        }
    }
    t[i - 1] = tmp;
}

/// libstdc++ `_S_threshold`.
const STD_THRESHOLD: usize = 16;

/// The order `grasp_nms` visits grasps in: `std::sort` (libstdc++) of indices by `scores`,
/// descending, with its tie order.
pub fn grasp_nms_order(scores: &[f64]) -> Vec<usize> {
    let mut a: Vec<usize> = (0..scores.len()).collect();
    let comp = |x: usize, y: usize| scores[x] > scores[y];
    let n = a.len();
    if n > 1 {
        let depth = 2 * (usize::BITS - 1 - n.leading_zeros()) as usize;
        introsort_loop(&mut a, 0, n, depth, &comp);
        final_insertion_sort(&mut a, 0, n, &comp);
    }
    a
}

fn introsort_loop(
    a: &mut [usize],
    first: usize,
    mut last: usize,
    mut depth: usize,
    comp: &impl Fn(usize, usize) -> bool,
) {
    while last - first > STD_THRESHOLD {
        if depth == 0 {
            heap_sort(&mut a[first..last], comp);
            return;
        }
        depth -= 1;
        let cut = unguarded_partition_pivot(a, first, last, comp);
        introsort_loop(a, cut, last, depth, comp);
        last = cut;
    }
}

fn unguarded_partition_pivot(
    a: &mut [usize],
    first: usize,
    last: usize,
    comp: &impl Fn(usize, usize) -> bool,
) -> usize {
    let mid = first + (last - first) / 2;
    move_median_to_first(a, first, first + 1, mid, last - 1, comp);
    // Unguarded partition of [first + 1, last) around a[first].
    let (mut lo, mut hi) = (first + 1, last);
    loop {
        while comp(a[lo], a[first]) {
            lo += 1;
        }
        hi -= 1;
        while comp(a[first], a[hi]) {
            hi -= 1;
        }
        if lo >= hi {
            return lo;
        }
        a.swap(lo, hi);
        lo += 1;
    }
}

fn move_median_to_first(
    a: &mut [usize],
    result: usize,
    x: usize,
    y: usize,
    z: usize,
    comp: &impl Fn(usize, usize) -> bool,
) {
    let pick = if comp(a[x], a[y]) {
        if comp(a[y], a[z]) {
            y
        } else if comp(a[x], a[z]) {
            z
        } else {
            x
        }
    } else if comp(a[x], a[z]) {
        x
    } else if comp(a[y], a[z]) {
        z
    } else {
        y
    };
    a.swap(result, pick);
}

fn final_insertion_sort(
    a: &mut [usize],
    first: usize,
    last: usize,
    comp: &impl Fn(usize, usize) -> bool,
) {
    if last - first > STD_THRESHOLD {
        insertion_sort(a, first, first + STD_THRESHOLD, comp);
        for i in first + STD_THRESHOLD..last {
            unguarded_linear_insert(a, i, comp);
        }
    } else {
        insertion_sort(a, first, last, comp);
    }
}

fn insertion_sort(
    a: &mut [usize],
    first: usize,
    last: usize,
    comp: &impl Fn(usize, usize) -> bool,
) {
    if first == last {
        return;
    }
    for i in first + 1..last {
        if comp(a[i], a[first]) {
            let val = a[i];
            a.copy_within(first..i, first + 1);
            a[first] = val;
        } else {
            unguarded_linear_insert(a, i, comp);
        }
    }
}

fn unguarded_linear_insert(a: &mut [usize], mut last: usize, comp: &impl Fn(usize, usize) -> bool) {
    let val = a[last];
    while comp(val, a[last - 1]) {
        a[last] = a[last - 1];
        last -= 1;
    }
    a[last] = val;
}

/// libstdc++'s `__partial_sort(first, last, last)`: `__make_heap` then `__sort_heap`.
fn heap_sort(a: &mut [usize], comp: &impl Fn(usize, usize) -> bool) {
    let len = a.len();
    if len < 2 {
        return;
    }
    // __make_heap
    let mut parent = (len - 2) / 2;
    loop {
        let value = a[parent];
        adjust_heap(a, parent, len, value, comp);
        if parent == 0 {
            break;
        }
        parent -= 1;
    }
    // __sort_heap: repeated __pop_heap(first, last - 1, last - 1)
    let mut last = len;
    while last > 1 {
        last -= 1;
        let value = a[last];
        a[last] = a[0];
        adjust_heap(a, 0, last, value, comp);
    }
}

/// libstdc++'s `__adjust_heap` followed by its `__push_heap`.
fn adjust_heap(
    a: &mut [usize],
    mut hole: usize,
    len: usize,
    value: usize,
    comp: &impl Fn(usize, usize) -> bool,
) {
    let top = hole;
    let mut second = hole;
    while second < (len.saturating_sub(1)) / 2 {
        second = 2 * (second + 1);
        if comp(a[second], a[second - 1]) {
            second -= 1;
        }
        a[hole] = a[second];
        hole = second;
    }
    if len % 2 == 0 && second == (len - 2) / 2 {
        second = 2 * (second + 1);
        a[hole] = a[second - 1];
        hole = second - 1;
    }
    // __push_heap
    while hole > top {
        let parent = (hole - 1) / 2;
        if !comp(a[parent], value) {
            break;
        }
        a[hole] = a[parent];
        hole = parent;
    }
    a[hole] = value;
}
