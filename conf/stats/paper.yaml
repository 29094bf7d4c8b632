# Statistics stage (analysis/): the user-study analysis of the paper's section "User study", and the
# simulated study (`simulate_ratings` stage) that stands in for the unpublished real ratings.

analysis:
  normality_alpha: 0.05            # Shapiro-Wilk on the rm-ANOVA residuals: p < alpha selects ART
  sphericity_alpha: 0.05           # Mauchly's test: p < alpha means sphericity is violated
  sphericity_correction: when_violated   # Greenhouse-Geisser: when_violated | always | never
  p_adjust: tukey                  # pairwise contrasts: tukey | holm | bonferroni | none
  incomplete: exclude              # a participant missing a cell: exclude (listwise, listed) | error
  rank_digits: 8                   # ARTool's rank.comparison.digits: aligned values rounded before ranking
  system_order: [GT, MM, ZEGGS, MG]
  style_order: [Happy, Sad, Relaxed, Old, Angry, Speech]
  studies_short: {naturalness: Nat., appropriateness: Appr., style: Style}

simulate:
  seed: 20230502
  scale: [0, 100]                  # MUSHRA-like slider, integer ratings
  systems: [GT, MM, ZEGGS, MG]
  styles: [Happy, Sad, Relaxed, Old, Angry, Speech]
  pages: 12                        # pages per participant; every page rates all four systems
  samples_per_style: 2             # style study: 6 styles x 2 samples = 12 pages
  two_factor_studies: [style]
  # 131 participants over the six runs, at least 20 each (paper: 131 in total, >= 20 per study)
  runs:
    - {study: naturalness, dataset: ours, participants: 22}
    - {study: appropriateness, dataset: ours, participants: 22}
    - {study: style, dataset: ours, participants: 22}
    - {study: naturalness, dataset: TSG, participants: 22}
    - {study: appropriateness, dataset: TSG, participants: 22}
    - {study: style, dataset: TSG, participants: 21}
  # shares of each system's latent variance: participant, page (stimulus), participant x system, residual
  # (with these shares and targets the default seed reproduces the paper's reported pattern of post-hoc
  # results: GT above all at p < .001; naturalness on ours MM ~ ZEGGS; appropriateness on ours ZEGGS > MM
  # at p < .01; TSG appropriateness MM ~ ZEGGS ~ MG; style MM < ZEGGS, MM ~ MG; a system x style interaction)
  variance:
    participant: 0.35
    page: 0.05
    participant_system: 0.08
    residual: 0.52
  # style study: latent shift of a system for a style (rating points; unlisted = 0). ZEGGS portrays Happy
  # worst (the paper's interaction figure); the shifts of a system sum to zero over styles.
  style_shift:
    ZEGGS: {Happy: -25, Sad: 5, Relaxed: 5, Old: 5, Angry: 5, Speech: 5}
    GT: {Sad: 4, Old: -4}
    MG: {Relaxed: 5, Angry: -5}
  # mean and SD of single ratings per study, dataset and system. MG and ZEGGS: the published values of the
  # paper's Table 2. GT and MM are not published: chosen plausibly (GT highest; naturalness on ours:
  # MM close to ZEGGS; appropriateness on ours: ZEGGS above MM; TSG appropriateness: MM level with ZEGGS
  # and MG; style: MM as low as MG).
  targets:
    naturalness:
      ours: {GT: [74.0, 18.0], MM: [54.0, 22.0], ZEGGS: [56.3, 22.2], MG: [11.8, 12.2]}
      TSG: {GT: [70.0, 19.0], MM: [45.0, 20.0], ZEGGS: [36.7, 18.4], MG: [32.7, 21.0]}
    appropriateness:
      ours: {GT: [71.0, 19.0], MM: [38.0, 21.0], ZEGGS: [48.9, 20.3], MG: [7.8, 9.6]}
      TSG: {GT: [68.0, 20.0], MM: [35.0, 21.0], ZEGGS: [38.3, 23.3], MG: [32.2, 20.6]}
    style:
      ours: {GT: [75.0, 20.0], MM: [14.0, 16.0], ZEGGS: [58.1, 25.9], MG: [12.9, 16.1]}
      TSG: {GT: [72.0, 21.0], MM: [20.0, 18.0], ZEGGS: [61.9, 23.3], MG: [19.8, 18.0]}
  tolerance: 2.0                   # every simulated mean and SD within this many points of its target
