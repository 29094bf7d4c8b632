# Reference numbers for tests/analysis: afex/car (rm-ANOVA, Mauchly, Greenhouse-Geisser),
# emmeans (multivariate pairwise contrasts), shapiro.test, and the aligned rank transform as ARTool
# computes it (ARTool itself is not packaged for Debian here, so its procedure is written out below with
# base R's ave/rank/aov: alignment by fixed-factor cell means, rank(round(aligned, 8)), aov with
# Error(participant), ART-C via a concatenated factor and emmeans on the aovlist).
# Run from the repository root:  Rscript tests/analysis/r/make_reference.R
# Writes tests/analysis/r/<design>/{ratings.csv, anova.csv, sphericity.csv, emmeans.csv, shapiro.csv,
# art.csv, artc.csv}; every number with sprintf("%.17g").
suppressPackageStartupMessages({ library(afex); library(emmeans) })
afex_options(emmeans_model = "multivariate")
out_root <- "tests/analysis/r"
SYS <- c("GT", "MM", "ZEGGS", "MG")
STY <- c("Happy", "Sad", "Relaxed", "Old", "Angry", "Speech")

fmt <- function(df) {
  for (j in seq_along(df)) if (is.numeric(df[[j]])) df[[j]] <- sprintf("%.17g", df[[j]])
  df
}
wcsv <- function(df, design, name) {
  dir.create(file.path(out_root, design), showWarnings = FALSE, recursive = TRUE)
  write.csv(fmt(df), file.path(out_root, design, name), row.names = FALSE, quote = TRUE, na = "")
}

# ---- simulated ratings -------------------------------------------------------------------------------
simulate <- function(study, dataset, n, systems, mu, sdv, styles = NULL, per_style = 2, pages = 12,
                     style_shift = NULL, floor_cell = NULL, integer = TRUE, lo = 0, hi = 100) {
  rows <- list()
  u <- rnorm(n, 0, sdv / 2)
  npage <- if (is.null(styles)) pages else length(styles) * per_style
  g <- rnorm(npage, 0, sdv / 4)
  for (p in seq_len(n)) for (k in seq_len(npage)) {
    st <- if (is.null(styles)) "" else styles[(k - 1) %/% per_style + 1]
    for (s in seq_along(systems)) {
      shift <- if (!is.null(style_shift) && st != "") style_shift[s, match(st, styles)] else 0
      y <- mu[s] + shift + u[p] + g[k] + rnorm(1, 0, sdv)
      y <- min(hi, max(lo, y))
      if (integer) y <- round(y)
      if (!is.null(floor_cell) && systems[s] == floor_cell[1] && st == floor_cell[2]) y <- lo
      rows[[length(rows) + 1]] <- data.frame(study = study, dataset = dataset,
        participant = sprintf("P%02d", p), page = k, system = systems[s], style = st, rating = y)
    }
  }
  do.call(rbind, rows)
}

# ---- rm-ANOVA (afex/car), emmeans, Shapiro-Wilk ------------------------------------------------------
parametric <- function(d, design, within, systems, styles) {
  d$system <- factor(d$system, levels = systems)
  if ("style" %in% within) d$style <- factor(d$style, levels = styles)
  d$participant <- factor(d$participant)
  a <- suppressWarnings(suppressMessages(aov_ez("participant", "rating", d, within = within,
                                                fun_aggregate = mean)))
  s <- summary(a$Anova, multivariate = FALSE)
  u <- as.data.frame(unclass(s$univariate.tests))
  u <- u[rownames(u) != "(Intercept)", ]
  eff <- rownames(u)
  out <- data.frame(effect = eff, df1 = u[["num Df"]], df2 = u[["den Df"]], SS = u[["Sum Sq"]],
                    SS_error = u[["Error SS"]], F = u[["F value"]], p = u[["Pr(>F)"]])
  out$pes <- out$SS / (out$SS + out$SS_error)
  wcsv(out, design, "anova.csv")
  if (length(s$sphericity.tests) > 0) {
    sp <- as.data.frame(unclass(s$sphericity.tests))
    adj <- as.data.frame(unclass(s$pval.adjustments))
    wcsv(data.frame(effect = rownames(sp), W = sp[["Test statistic"]], p = sp[["p-value"]],
                    eps_GG = adj[rownames(sp), "GG eps"], p_GG = adj[rownames(sp), "Pr(>F[GG])"]),
         design, "sphericity.csv")
  }
  terms <- c(as.list(within), if (length(within) == 2) list(within) else list())
  em_rows <- list()
  for (tm in terms) {
    em <- emmeans(a, specs = tm, model = "multivariate")
    for (adj in c("tukey", "holm", "bonferroni", "none")) {
      cs <- as.data.frame(summary(pairs(em), adjust = adj))
      lab <- as.character(cs$contrast)
      if (length(tm) == 2) {
        # emmeans labels interaction cells "GT Happy"; write them as "GT,Happy"
        grid <- as.data.frame(summary(em))
        cells <- paste(grid[[tm[1]]], grid[[tm[2]]])
        cells_c <- paste(grid[[tm[1]]], grid[[tm[2]]], sep = ",")
        ij <- combn(length(cells), 2)
        lab <- paste(cells_c[ij[1, ]], "-", cells_c[ij[2, ]])
        stopifnot(all(as.character(cs$contrast) == paste(cells[ij[1, ]], "-", cells[ij[2, ]])))
      }
      em_rows[[length(em_rows) + 1]] <- data.frame(term = paste(tm, collapse = ":"), contrast = lab,
        estimate = cs$estimate, SE = cs$SE, df = cs$df, t = cs$t.ratio, p = cs$p.value, adjust = adj)
    }
  }
  wcsv(do.call(rbind, em_rows), design, "emmeans.csv")
  # Shapiro-Wilk on participant cell means: pooled residuals and per cell
  cellvars <- within
  cm <- aggregate(d$rating, d[c("participant", cellvars)], mean)
  names(cm)[ncol(cm)] <- "y"
  # listwise, as afex: only participants with every cell
  ncell <- nrow(unique(cm[cellvars]))
  cnt <- table(as.character(cm$participant))
  cm <- cm[as.character(cm$participant) %in% names(cnt)[cnt == ncell], ]
  cm$res <- cm$y - ave(cm$y, cm[cellvars])
  sw <- function(x) tryCatch({ t <- shapiro.test(x); c(t$statistic, t$p.value) }, error = function(e) c(NA, NA))
  r <- sw(cm$res)
  rows <- list(data.frame(scope = "residuals", system = "", style = "", W = r[1], p = r[2]))
  keys <- unique(cm[cellvars])
  for (i in seq_len(nrow(keys))) {
    sel <- Reduce(`&`, lapply(cellvars, function(v) cm[[v]] == keys[i, v]))
    r <- sw(cm$y[sel])
    rows[[length(rows) + 1]] <- data.frame(scope = "cell", system = as.character(keys$system[i]),
      style = if ("style" %in% cellvars) as.character(keys$style[i]) else "", W = r[1], p = r[2])
  }
  wcsv(do.call(rbind, rows), design, "shapiro.csv")
}

# ---- ART as ARTool computes art(y ~ A*B + Error(participant)) ---------------------------------------
art_aligned_ranks <- function(cm, fixed) {
  y <- cm$y
  mu <- mean(y)
  full <- ave(y, cm[fixed])
  res <- y - full
  if (length(fixed) == 1) {
    eff <- list(full - mu)
    names(eff) <- fixed
  } else {
    ma <- ave(y, cm[fixed[1]]); mb <- ave(y, cm[fixed[2]])
    eff <- list(ma - mu, mb - mu, full - ma - mb + mu)
    names(eff) <- c(fixed, paste(fixed, collapse = ":"))
  }
  lapply(eff, function(e) rank(round(res + e, 8)))
}

within_row <- function(fit, term) {
  tab <- summary(fit)[["Error: Within"]][[1]]
  rn <- trimws(rownames(tab))
  i <- which(rn == term)
  c(df1 = tab[i, "Df"], df2 = tab[nrow(tab), "Df"], SS = tab[i, "Sum Sq"], F = tab[i, "F value"],
    p = tab[i, "Pr(>F)"])
}

art_anova <- function(cm, design, fixed) {
  ranks <- art_aligned_ranks(cm, fixed)
  f <- as.formula(paste("r ~", paste(fixed, collapse = "*"), "+ Error(participant)"))
  rows <- list()
  for (tm in names(ranks)) {
    dd <- cm; dd$r <- ranks[[tm]]
    fit <- suppressWarnings(aov(f, data = dd))
    w <- within_row(fit, tm)
    rows[[length(rows) + 1]] <- data.frame(effect = tm, df1 = w[["df1"]], df2 = w[["df2"]], F = w[["F"]],
                                           p = w[["p"]], rank_sum = sum(ranks[[tm]]))
  }
  wcsv(do.call(rbind, rows), design, "art.csv")
  # the aligned ranks themselves, so a test can pin the alignment and tie handling
  rk <- cm[c("participant", fixed)]
  for (tm in names(ranks)) rk[[paste0("rank_", tm)]] <- ranks[[tm]]
  wcsv(rk, design, "art_ranks.csv")
}

artc <- function(cm, design, fixed, levels_list) {
  rows <- list()
  terms <- c(as.list(fixed), if (length(fixed) == 2) list(fixed) else list())
  for (tm in terms) {
    dd <- cm
    if (length(tm) == 2) {
      # ART-C: concatenate the term's factors into one factor (cells in emmeans order, first factor fastest)
      g <- expand.grid(a = levels_list[[1]], b = levels_list[[2]], stringsAsFactors = FALSE)
      lv <- paste(g$a, g$b, sep = ",")
      dd$cc <- factor(paste(dd[[tm[1]]], dd[[tm[2]]], sep = ","), levels = lv)
      model_fixed <- "cc"
      dd$r <- art_aligned_ranks(dd, "cc")[["cc"]]
      spec <- "cc"
    } else {
      model_fixed <- fixed
      dd$r <- art_aligned_ranks(dd, fixed)[[tm]]
      spec <- tm
    }
    f <- as.formula(paste("r ~", paste(model_fixed, collapse = "*"), "+ Error(participant)"))
    # do.call puts the formula and data into the call, where emmeans looks for them again
    fit <- suppressWarnings(do.call(aov, list(formula = f, data = dd)))
    em <- suppressMessages(emmeans(fit, specs = spec))
    for (adj in c("tukey", "holm", "bonferroni", "none")) {
      cs <- as.data.frame(summary(pairs(em), adjust = adj))
      rows[[length(rows) + 1]] <- data.frame(term = paste(tm, collapse = ":"),
        contrast = as.character(cs$contrast), estimate = cs$estimate, SE = cs$SE, df = cs$df,
        t = cs$t.ratio, p = cs$p.value, adjust = adj)
    }
  }
  wcsv(do.call(rbind, rows), design, "artc.csv")
}

cell_means <- function(d, fixed, levels_list) {
  cm <- aggregate(d$rating, d[c("participant", fixed)], mean)
  names(cm)[ncol(cm)] <- "y"
  for (i in seq_along(fixed)) cm[[fixed[i]]] <- factor(cm[[fixed[i]]], levels = levels_list[[i]])
  cm$participant <- factor(cm$participant)
  cm
}

run_design <- function(d, design, within, levels_list, art_only = FALSE) {
  wcsv(d, design, "ratings.csv")
  if (!art_only) parametric(d, design, within, levels_list[[1]], if (length(levels_list) > 1) levels_list[[2]] else NULL)
  cm <- cell_means(d, within, levels_list)
  art_anova(cm, design, within)
  if (!art_only) artc(cm, design, within, levels_list)
}

set.seed(20230131)
# 1. one factor, as the naturalness study: 12 participants x 12 pages, integer ratings, MG near the floor
d1 <- simulate("naturalness", "ours", 12, SYS, mu = c(75, 55, 50, 8), sdv = 15, pages = 6)
run_design(d1, "one_factor", "system", list(SYS))

# 2. two factors, as the style study: 20 participants, 6 styles x 2 samples, a constant floor cell
shift <- matrix(rnorm(length(SYS) * length(STY), 0, 8), nrow = length(SYS))
d2 <- simulate("style", "TSG", 20, SYS, mu = c(72, 20, 60, 15), sdv = 18, styles = STY,
               style_shift = shift, floor_cell = c("MG", "Sad"))
run_design(d2, "two_factor", c("system", "style"), list(SYS, STY))

# 3. the same study with one participant missing a cell: afex drops that participant (listwise)
d3 <- d2[!(d2$participant == "P07" & d2$system == "ZEGGS" & d2$style == "Old"), ]
run_design(d3, "two_factor_incomplete", c("system", "style"), list(SYS, STY))

# 4. other labels (first-appearance order), a two-level factor, real-valued ratings on a 1-7 scale
lab_sys <- c("beta", "alpha", "gamma")
lab_sty <- c("loud", "soft")
d4 <- simulate("clarity", "lab", 9, lab_sys, mu = c(4, 3.5, 5), sdv = 1, styles = lab_sty,
               style_shift = matrix(c(0, 0.5, -0.3, 0.2, 0.1, -0.4), nrow = 3), per_style = 3,
               integer = FALSE, lo = 1, hi = 7)
run_design(d4, "labels_two_level", c("system", "style"), list(lab_sys, lab_sty))

# 5. unbalanced ART: one rating per cell, integer with many ties, 13 participant x cell rows missing
d5 <- simulate("appropriateness", "ours", 10, c("GT", "MM", "MG"), mu = c(70, 40, 10), sdv = 12,
               styles = c("Happy", "Sad", "Old"), per_style = 1)
d5$rating <- round(d5$rating / 10) * 10
d5 <- d5[-sample(nrow(d5), 13), ]
run_design(d5, "unbalanced_two", c("system", "style"), list(c("GT", "MM", "MG"), c("Happy", "Sad", "Old")),
           art_only = TRUE)

# 6. unbalanced one-factor ART
d6 <- simulate("naturalness", "TSG", 11, SYS, mu = c(70, 45, 40, 30), sdv = 15, pages = 1)
d6 <- d6[-sample(nrow(d6), 6), ]
run_design(d6, "unbalanced_one", "system", list(SYS), art_only = TRUE)
cat("reference written\n")

# 7. an incomplete study, as real rating files are (appended last: the designs above keep their draws):
# participants who missed pages or single ratings. Descriptives are over EVERY rating (base R aggregate);
# the repeated-measures tests (afex, ART) over complete cases; excluded.csv lists who lacks a cell.
d7 <- simulate("style", "ours", 16, c("GT", "ZEGGS", "MG"), mu = c(70, 55, 20), sdv = 15,
               styles = c("Happy", "Sad", "Old"), per_style = 2)
drop <- (d7$participant == "P03" & d7$page == 1) |                                 # a page: still complete
  (d7$participant == "P05" & d7$system == "ZEGGS" & d7$style == "Sad") |           # one cell: excluded
  (d7$participant == "P09" & d7$page %in% c(3, 4)) |                               # a style: excluded
  (d7$participant == "P12" & d7$system == "GT" & d7$page == 5) |                   # one rating: complete
  (d7$participant == "P14" & d7$system == "MG")                                    # a system: excluded
d7 <- d7[!drop, ]
within7 <- c("system", "style")
lev7 <- list(c("GT", "ZEGGS", "MG"), c("Happy", "Sad", "Old"))
wcsv(d7, "incomplete_study", "ratings.csv")
parametric(d7, "incomplete_study", within7, lev7[[1]], lev7[[2]])
desc <- function(x) c(n = length(x), mean = mean(x), sd = sd(x), median = median(x))
marg <- aggregate(rating ~ system, d7, desc)
cellw <- aggregate(rating ~ system + style, d7, desc)
wcsv(rbind(data.frame(system = marg$system, style = "", as.data.frame(marg$rating)),
           data.frame(system = cellw$system, style = cellw$style, as.data.frame(cellw$rating))),
     "incomplete_study", "descriptives.csv")
cnt7 <- table(unique(d7[c("participant", "system", "style")])$participant)
complete7 <- names(cnt7)[cnt7 == 9]
wcsv(data.frame(participant = sort(names(cnt7)[cnt7 < 9])), "incomplete_study", "excluded.csv")
cm7 <- cell_means(d7[d7$participant %in% complete7, ], within7, lev7)
cm7$participant <- droplevels(cm7$participant)
art_anova(cm7, "incomplete_study", within7)
cat("incomplete study written\n")
