function varargout = prfit(cmd, varargin)
% PRFIT  MATLAB/Octave client of the prfit evaluation server (docs/interfaces.md §4).
%
%   p = prfit('connect')                      service $PRFIT_SERVICE, else 'prfit'; deadline 60 s
%   p = prfit('connect', service)             '' = $PRFIT_SERVICE, else 'prfit'
%   p = prfit('connect', service, deadline_s) deadline of every call, in seconds
%   m = prfit('load', p, structure)           e.g. '6-RUS:G6P4' or 'null:3' on the HRC task
%   m = prfit('load', p, structure, task)     task: 'hrc' or the text of a task TOML file
%   [lb, ub, names] = prfit('bounds', p, m)   1-by-dim bounds of the normalized parameters
%                                             (docs/model.md §1.7) and their names (cellstr)
%   r = prfit('evaluate', p, m, X)            X: n-by-dim, one particle per row
%   prfit('close', p)                         free the connection
%
% m is a struct: id (uint64), dim, record_width, n_objectives, n_constraints, lower, upper,
% names, units, objectives, objective_units, constraints, constraint_units.
% r is a struct with one row per particle: fval, stage (code), stage_name (cellstr),
% assembly_mode (NaN = none), eval_us, objectives (normalized, to minimize), physical (SI),
% constraints (raw g, <= 0 feasible). Particles outside [lb, ub] are stage 'invalid_input'.
%
% Errors have identifiers 'prfit:<status>' (e.g. 'prfit:no_server', 'prfit:timeout') or
% 'prfit:usage'. The work is done by the MEX file prfit_mex (client/matlab/prfit_mex.c over the C
% library client/c); see client/matlab/README.md for building it.
%
% SPDX-License-Identifier: MIT OR Apache-2.0
  switch cmd
    case 'connect'
      service = '';
      deadline_s = 60;
      if numel(varargin) >= 1, service = varargin{1}; end
      if numel(varargin) >= 2, deadline_s = varargin{2}; end
      if numel(varargin) > 2, usage_error('p = prfit(''connect'', service, deadline_s)'); end
      varargout{1} = struct('handle', prfit_mex('connect', service, deadline_s), 'service', service);
    case 'load'
      if numel(varargin) < 2 || numel(varargin) > 3, usage_error('m = prfit(''load'', p, structure, task)'); end
      task = 'hrc';
      if numel(varargin) == 3, task = varargin{3}; end
      m = prfit_mex('load', connection(varargin{1}), varargin{2}, task);
      m.structure = varargin{2};
      varargout{1} = m;
    case 'bounds'
      if numel(varargin) ~= 2, usage_error('[lb, ub, names] = prfit(''bounds'', p, m)'); end
      m = prfit_mex('layout', connection(varargin{1}), model_id(varargin{2}));
      varargout = {m.lower, m.upper, m.names};
    case 'evaluate'
      if numel(varargin) ~= 3, usage_error('r = prfit(''evaluate'', p, m, X)'); end
      varargout{1} = prfit_mex('evaluate', connection(varargin{1}), model_id(varargin{2}), varargin{3});
    case 'close'
      if numel(varargin) ~= 1, usage_error('prfit(''close'', p)'); end
      prfit_mex('close', connection(varargin{1}));
    otherwise
      usage_error(sprintf('unknown command ''%s'' (connect, load, bounds, evaluate, close)', cmd));
  end
end

function h = connection(p)
  if ~isstruct(p) || ~isfield(p, 'handle')
    usage_error('p must be the result of prfit(''connect'', ...)');
  end
  h = p.handle;
end

function id = model_id(m)
  if ~isstruct(m) || ~isfield(m, 'id')
    usage_error('m must be the result of prfit(''load'', ...)');
  end
  id = m.id;
end

function usage_error(msg)
  error('prfit:usage', 'prfit: %s', msg);
end
