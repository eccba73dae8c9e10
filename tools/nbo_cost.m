function [J, trace_terms, comm_terms, ectg_terms] = nbo_cost (u, d)
  % NBO cost of docs/model.md (9), the paper's fmincon formulation, in Octave (mirror of
  % nbo_casadi/reference.py nbo_cost; written for tools/fmincon_compare.py).
  %
  %   u  N x H x 2 controls (f, phi) of every UAV, single shooting
  %   d  struct decoded from the JSON that fmincon_compare.py writes (see nbo_fmincon.m)
  %
  %   s_{k+1}  = kin(s_k, a_k),  V' = min(max(V + f T, Vmin), Vmax)  (clip in the simulation)
  %   xi_{k+1} = F xi_k,  P- = F P F' + Q
  %   P+ = update(P-, R(xi_{k+1}, s^j_{k+1})) for each booked sensor j, Pd of it with a
  %        sensor that misses and a sensing-aware plan (P- - Pd (P- - update(P-)), pd_of;
  %        with clutter q2 instead of Pd, share_of)
  %   P+ = update(P+, R(xi_{l_k}, s^{g_k}_{l_k})) if a message (g_k, l_k) has a path: booked
  %        at node k + 1 + d.delay, d.keep = 1 - p of it (P+ - keep (P+ - update(P+))); after
  %        the horizon in the end covariance the ECTG starts from
  %   J  = sum_k [ sum_m trace(P+_{m,k+1}) + beta alpha D_k ] + sum_m ECTG_m
  %   ECTG_m = w sum_{j=1}^{n_m} trace(F^j P+_{m,H} F^j' + Q(jT))  (d.ectg_weight = w;
  %   n_m the soft-minimum UAV-to-target distance at node H over Vmax T; real n_m through
  %   Faulhaber's sums of the cubic in j, here evaluated term by term)
  % Plan nodes are 0-based in the comments (node 0 = now); Octave arrays are 1-based.
  N = size (d.uav_states, 1);
  H = size (u, 2);
  M = size (d.track_means, 1);
  L = d.L;
  T = d.T;
  F = eye (4);  F(1, 3) = T;  F(2, 4) = T;
  Q = d.q_tilde * [T^3/3, 0, T^2/2, 0; 0, T^3/3, 0, T^2/2; T^2/2, 0, T, 0; 0, T^2/2, 0, T];
  Hm = [eye(2), zeros(2)];

  traj = zeros (H + 1, N, 4);           % traj(n + 1, j, :) = state of UAV j at node n
  for j = 1:N
    s = d.uav_states(j, :);
    traj(1, j, :) = s;
    for k = 1:H
      f = u(j, k, 1);  phi = u(j, k, 2);
      s = [s(1) + s(3) * T * cos(s(4)), s(2) + s(3) * T * sin(s(4)), ...
           min(max(s(3) + f * T, d.v_min), d.v_max), s(4) + d.g * T * tan(phi) / s(3)];
      traj(k + 1, j, :) = s;
    end
  end

  % Dijkstra length (Floyd-Warshall on N nodes) at each plan step; NaN = no path
  lengths = nan (1, H);
  for k = 1:H
    g = d.sequence(k, 1);
    if g == 0
      continue;
    end
    W = inf (N);
    for a = 1:N
      W(a, a) = 0;
      for b = 1:N
        if a != b
          dist = norm (uav_xy (traj, d, a, k - 1) - uav_xy (traj, d, b, k - 1));
          if dist < d.comm_range
            W(a, b) = dist;
          end
        end
      end
    end
    for c = 1:N
      W = min (W, W(:, c) + W(c, :));
    end
    if isfinite (W(d.agent, g))
      lengths(k) = W(d.agent, g);
    end
  end

  trace_terms = zeros (M, H);
  ectg_terms = zeros (M, 1);
  for m = 1:M
    xi = zeros (H + 1, 4);
    xi(1, :) = d.track_means(m, :);
    for n = 1:H
      xi(n + 1, :) = (F * xi(n, :)')';
    end
    P = reshape (d.track_covs(m, :, :), 4, 4);
    for k = 1:H                         % plan step k - 1
      P = F * P * F' + Q;
      for j = 1:N
        if d.sense(j)
          txy = xi(k + 1, 1:2);  uxy = uav_xy (traj, d, j, k);  R = sensor_cov (txy, uxy, d);
          if d.pd_booked
            P = P - share_of (P, R, txy, uxy, d) * (P - kupdate (P, R, Hm));
          else                          % a sensor that sees everything: the whole update
            P = kupdate (P, R, Hm);
          end
        end
      end
      sent = k - d.delay;               % the plan step whose message arrives now
      if sent >= 1
        P = booked (P, sent, m, xi, traj, lengths, d, Hm);
      end
      trace_terms(m, k) = trace (P);
    end
    if d.ectg_weight > 0
      for sent = max (H - d.delay, 0) + 1:H   % arriving after the horizon: in the ECTG's P
        P = booked (P, sent, m, xi, traj, lengths, d, Hm);
      end
      ectg_terms(m) = d.ectg_weight * travel_ectg (P, xi(H + 1, 1:2), traj, H, T, Q, F, d);
    end
  end
  comm_terms = zeros (1, H);
  for k = 1:H
    if d.sequence(k, 1) != 0
      D = lengths(k);
      if isnan (D)
        D = d.no_path_cost;
      end
      comm_terms(k) = d.beta * d.alpha * D;
    end
  end
  J = sum (trace_terms(:)) + sum (comm_terms) + sum (ectg_terms);
end

function P = booked (P, sent, m, xi, traj, lengths, d, Hm)
  % d.keep = 1 - p of the update by the message of plan step sent (1-based), if it has one
  g = d.sequence(sent, 1);  lag = d.sequence(sent, 2);
  if g != 0 && ! isnan (lengths(sent))
    n = sent - 1 - lag;                 % node of the booked observation
    if n < 0
      txy = reshape (d.track_history(d.L + n + 1, m, :), 1, 2);
    else
      txy = xi(n + 1, 1:2);
    end
    uxy = uav_xy (traj, d, g, n);  R = sensor_cov (txy, uxy, d);
    Pu = kupdate (P, R, Hm);
    if d.pd_booked                      % expected: arrival, detection
      P = P - d.keep * share_of (P, R, txy, uxy, d) * (P - Pu);
    else                                % expected over arrival
      P = P - d.keep * (P - Pu);
    end
  end
end

function c = travel_ectg (P, txy, traj, H, T, Q, F, d)
  % sum over the travel of the predicted trace, G(j) = trace(F^j P F^j' + Q_j) a cubic in
  % j: its coefficients from G(0..3), then S_p(n) = sum_{j=1}^n j^p for real n
  N = size (traj, 2);
  inv = 0;
  for j = 1:N
    if d.ectg_team || d.sense(j)
      dist = sqrt (sum ((txy - reshape (traj(H + 1, j, 1:2), 1, 2)).^2) + 1);
      inv = inv + (dist / (d.v_max * T))^(-8);
    end
  end
  n = inv^(-1 / 8);
  G = zeros (4, 1);  Pj = P;  Qj = zeros (4);
  for j = 0:3
    G(j + 1) = trace (Pj + Qj);
    Pj = F * Pj * F';  Qj = F * Qj * F' + Q;
  end
  coef = [ones(4, 1), (0:3)', ((0:3)').^2, ((0:3)').^3] \ G;
  S = [n; n * (n + 1) / 2; n * (n + 1) * (2 * n + 1) / 6; (n * (n + 1) / 2)^2];
  c = coef' * S;
end

function xy = uav_xy (traj, d, j, n)
  % UAV j at plan node n (0-based); n < 0: the known history (d.uav_history is L x N x 2)
  if n < 0
    xy = reshape (d.uav_history(d.L + n + 1, j, :), 1, 2);
  else
    xy = reshape (traj(n + 1, j, 1:2), 1, 2);
  end
end

function R = sensor_cov (txy, uxy, d)
  dx = txy(1) - uxy(1);  dy = txy(2) - uxy(2);
  r = sqrt (dx^2 + dy^2 + d.altitude^2);
  b = atan2 (dy, dx);
  G = [cos(b), -sin(b); sin(b), cos(b)];
  var_g = (d.range_std_frac * sqrt (dx^2 + dy^2))^2 + (d.bearing_std * d.altitude)^2;
  R = G * diag ([var_g, (d.bearing_std * r)^2]) * G';   % ground share of range and angle
end

function q = share_of (P, R, txy, uxy, d)
  % the booked share of an update: Pd, or with clutter (d.clutter_rate > 0) the PDA
  % information reduction q2 = Pd P_G / (1 + a n max(Pd, 1e-3)^-b), n = lambda gamma
  % sqrt(det S) / R_max^2, S = P(1:2, 1:2) + R, gamma = -2 log(1 - P_G)
  q = pd_of (txy, uxy, d);
  if d.pd_booked && d.clutter_rate > 0
    gamma = -2 * log (1 - d.gate_probability);
    n = d.clutter_rate * gamma * sqrt (det (P(1:2, 1:2) + R)) / d.max_range^2;
    q = q * d.gate_probability / (1 + d.q2_a * n * max (q, 1e-3)^(-d.q2_b));
  end
end

function p = pd_of (txy, uxy, d)
  % the booked detection probability: 1 (d.pd_booked = 0), pd0 with no range limit, else
  % pd0 (10 t^3 - 15 t^4 + 6 t^5), t = (R_max - rho) / w clipped to [0, 1], rho the ground
  % range regularised by 1 mm
  if ! d.pd_booked
    p = 1;
  elseif d.max_range == 0
    p = d.pd0;
  else
    rho = sqrt ((txy(1) - uxy(1))^2 + (txy(2) - uxy(2))^2 + 1e-6);
    t = min (max ((d.max_range - rho) / d.range_falloff, 0), 1);
    p = d.pd0 * (10 * t^3 - 15 * t^4 + 6 * t^5);
  end
end

function P = kupdate (P, R, Hm)
  K = P * Hm' / (Hm * P * Hm' + R);
  P = (eye (4) - K * Hm) * P;
end
