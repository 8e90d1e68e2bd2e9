//! Input selection (Jang 1996): candidate input sets are trained briefly and ranked by their
//! checking RMSE.
//!
//! Owns: sequential forward search and exhaustive search over candidate columns, run in
//! parallel over the candidate sets, with the table of every tried set. Leaves to others: which
//! lagged signals the candidate columns are (`quadid.anfis.select_inputs`).
//!
//! Every trial is a grid partition with `mfs` MFs per input trained for `epochs` epochs by
//! [`super::train()`]; it is scored by the checking RMSE of its best epoch. Forward search adds,
//! at each stage, the candidate whose set scores best, up to `max_inputs` inputs. Exhaustive
//! search tries every set of exactly `max_inputs` candidates. Results are in a fixed order
//! (stage, then candidate order), so the table is the same for any thread count.

use rayon::prelude::*;

use super::train::{check_xy, train, TrainOptions};
use super::{grid, Inputs, MfKind};
use crate::error::{Error, Result};

/// Largest number of candidate sets one search may train.
pub const MAX_TRIALS: usize = 100_000;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SelectMethod {
    Sfs,
    Exhaustive,
}

impl SelectMethod {
    pub fn parse(s: &str) -> Result<SelectMethod> {
        match s {
            "sfs" => Ok(SelectMethod::Sfs),
            "exhaustive" => Ok(SelectMethod::Exhaustive),
            other => Err(Error::invalid("method", other, "'sfs' or 'exhaustive'")),
        }
    }
}

#[derive(Debug, Clone)]
pub struct SelectOptions {
    pub method: SelectMethod,
    pub max_inputs: usize,
    pub mfs: usize,
    pub kind: MfKind,
    pub train: TrainOptions,
}

/// One tried candidate set.
#[derive(Debug, Clone, PartialEq)]
pub struct Trial {
    /// Stage (number of inputs minus one for forward search; 0 for exhaustive search).
    pub stage: usize,
    pub inputs: Vec<usize>,
    pub rmse_train: f64,
    pub rmse_check: f64,
}

#[derive(Debug, Clone, PartialEq)]
pub struct Selection {
    /// Selected candidate columns, in the order they were added.
    pub selected: Vec<usize>,
    pub trials: Vec<Trial>,
}

fn columns(x: &Inputs<'_>, cols: &[usize]) -> Vec<f64> {
    let mut out = Vec::with_capacity(x.rows() * cols.len());
    for k in 0..x.rows() {
        let r = x.row(k);
        out.extend(cols.iter().map(|&c| r[c]));
    }
    out
}

fn trial(x: &Inputs<'_>, y: &[f64], xc: &Inputs<'_>, yc: &[f64], cols: &[usize], stage: usize, o: &SelectOptions) -> Result<Trial> {
    let a = columns(x, cols);
    let b = columns(xc, cols);
    let xa = Inputs::new(&a, cols.len(), "X")?;
    let xb = Inputs::new(&b, cols.len(), "check X")?;
    let rb = grid(&xa, &vec![o.mfs; cols.len()], o.kind, o.train.order)?;
    let r = train(&xa, y, Some((&xb, yc)), &rb, &o.train)?;
    Ok(Trial { stage, inputs: cols.to_vec(), rmse_train: r.rmse_train, rmse_check: r.rmse_check })
}

fn binomial(n: usize, k: usize) -> usize {
    let mut c: usize = 1;
    for i in 0..k.min(n) {
        c = c.saturating_mul(n - i) / (i + 1);
    }
    c
}

/// Searches the candidate columns of `x` (checking data `xc`) for the best input set.
pub fn select_inputs(x: &Inputs<'_>, y: &[f64], xc: &Inputs<'_>, yc: &[f64], o: &SelectOptions) -> Result<Selection> {
    let nc = x.n;
    if xc.n != nc {
        return Err(Error::shape("check X", format!("{nc} candidate columns"), xc.n));
    }
    check_xy(x, y, "X", "y")?;
    check_xy(xc, yc, "check X", "check y")?;
    if o.max_inputs == 0 || o.max_inputs > nc {
        return Err(Error::invalid("max_inputs", o.max_inputs, &format!("must be in 1..{nc} (the number of candidates)")));
    }
    if o.mfs == 0 {
        return Err(Error::invalid("mfs", 0, "at least one MF per input"));
    }
    // Every set of max_inputs inputs must fit the rule bound: refuse before training any.
    let rules = (0..o.max_inputs).try_fold(1usize, |a, _| a.checked_mul(o.mfs)).unwrap_or(usize::MAX);
    super::check_rule_count(rules, o.max_inputs, o.train.order)?;
    let n_trials = match o.method {
        SelectMethod::Sfs => (0..o.max_inputs).map(|s| nc - s).sum(),
        SelectMethod::Exhaustive => binomial(nc, o.max_inputs),
    };
    if n_trials > MAX_TRIALS {
        return Err(Error::ResourceLimit { what: "candidate input sets".into(), requested: n_trials, limit: MAX_TRIALS });
    }
    let mut trials = Vec::new();
    let selected = match o.method {
        SelectMethod::Sfs => {
            let mut sel: Vec<usize> = Vec::new();
            for stage in 0..o.max_inputs {
                let cands: Vec<usize> = (0..nc).filter(|c| !sel.contains(c)).collect();
                let res: Vec<Trial> = cands
                    .par_iter()
                    .map(|&c| {
                        let mut cols = sel.clone();
                        cols.push(c);
                        trial(x, y, xc, yc, &cols, stage, o)
                    })
                    .collect::<Result<Vec<_>>>()?;
                let best = res.iter().min_by(|a, b| a.rmse_check.total_cmp(&b.rmse_check)).map(|t| t.inputs.clone());
                trials.extend(res);
                match best {
                    Some(b) => sel = b,
                    None => break,
                }
            }
            sel
        }
        SelectMethod::Exhaustive => {
            let mut sets = Vec::with_capacity(n_trials);
            let mut idx: Vec<usize> = (0..o.max_inputs).collect();
            loop {
                sets.push(idx.clone());
                // Next combination in lexicographic order.
                let k = o.max_inputs;
                let mut i = k;
                while i > 0 && idx[i - 1] == nc - k + i - 1 {
                    i -= 1;
                }
                if i == 0 {
                    break;
                }
                idx[i - 1] += 1;
                for j in i..k {
                    idx[j] = idx[j - 1] + 1;
                }
            }
            let res: Vec<Trial> = sets.par_iter().map(|cols| trial(x, y, xc, yc, cols, 0, o)).collect::<Result<Vec<_>>>()?;
            let best = res.iter().min_by(|a, b| a.rmse_check.total_cmp(&b.rmse_check)).map(|t| t.inputs.clone()).unwrap_or_default();
            trials.extend(res);
            best
        }
    };
    Ok(Selection { selected, trials })
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn forward_search_finds_the_relevant_columns() {
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        let n = 600;
        let nc = 5;
        let x: Vec<f64> = (0..nc * n).map(|_| rng.random_range(-1.0..1.0)).collect();
        let y: Vec<f64> = (0..n).map(|k| (2.0 * x[k * nc + 3]).sin() + 0.5 * x[k * nc + 1]).collect();
        let xi = Inputs::new(&x[..nc * 400], nc, "X").unwrap();
        let xc = Inputs::new(&x[nc * 400..], nc, "X").unwrap();
        let o = SelectOptions {
            method: SelectMethod::Sfs,
            max_inputs: 2,
            mfs: 2,
            kind: MfKind::Gaussian,
            train: TrainOptions { epochs: 2, ..Default::default() },
        };
        let s = select_inputs(&xi, &y[..400], &xc, &y[400..], &o).unwrap();
        assert_eq!(s.selected, vec![3, 1]);
        assert_eq!(s.trials.len(), 5 + 4);
        let e = select_inputs(&xi, &y[..400], &xc, &y[400..], &SelectOptions { method: SelectMethod::Exhaustive, ..o }).unwrap();
        assert_eq!(e.trials.len(), 10);
        let mut sel = e.selected.clone();
        sel.sort();
        assert_eq!(sel, vec![1, 3]);
    }
}
